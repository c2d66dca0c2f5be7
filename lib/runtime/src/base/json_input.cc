#include "woc/runtime/base/json_input.h"

#include "woc/runtime/base/file_reading.h"

namespace woc {
namespace {

using Json = nlohmann::json;

// Containers nested deeper than this in a quoted value are shown as [...] or {...}.
constexpr int kDescribeDepth = 2;

std::string DumpScalar(const Json& value) {
  return value.dump(-1, ' ', false, Json::error_handler_t::replace);
}

// Appends a rendering of `value` to `out`, stopping once `out` passes `limit` characters. The
// recursion is bounded by kDescribeDepth, not by the input.
void Describe(const Json& value, int depth, size_t limit, std::string& out) {
  if (out.size() > limit) return;
  if (!value.is_structured()) {
    // A string may be huge: quote a prefix only (the replace handler keeps it printable even
    // when the cut splits a UTF-8 sequence).
    if (value.is_string() && value.get_ref<const std::string&>().size() > limit) {
      out += DumpScalar(Json(value.get_ref<const std::string&>().substr(0, limit)));
    } else {
      out += DumpScalar(value);
    }
    return;
  }
  const bool is_array = value.is_array();
  if (value.empty()) {
    out += is_array ? "[]" : "{}";
    return;
  }
  if (depth >= kDescribeDepth) {
    out += is_array ? "[...]" : "{...}";
    return;
  }
  out += is_array ? '[' : '{';
  bool first = true;
  for (auto it = value.begin(); it != value.end() && out.size() <= limit; ++it) {
    if (!first) out += ", ";
    first = false;
    if (!is_array) out += DumpScalar(Json(it.key())) + ": ";
    Describe(it.value(), depth + 1, limit, out);
  }
  out += is_array ? ']' : '}';
}

// The longest prefix of `text` of at most `size` bytes that does not cut a UTF-8 sequence.
std::string Utf8Prefix(const std::string& text, size_t size) {
  if (size >= text.size()) return text;
  while (size > 0 && (static_cast<unsigned char>(text[size]) & 0xC0) == 0x80) --size;
  return text.substr(0, size);
}

// nlohmann's message without its "[json.exception.parse_error.101] " tag, printable, and short:
// its "last read" part quotes the input, which may be long or not UTF-8.
std::string ParserMessage(const Json::exception& error) {
  std::string text = error.what();
  const size_t tag_end = text.find("] ");
  if (text.rfind("[json.exception.", 0) == 0 && tag_end != std::string::npos) {
    text.erase(0, tag_end + 2);
  }
  const std::string quoted = DumpScalar(Json(Utf8Prefix(text, 200)));
  return quoted.substr(1, quoted.size() - 2);
}

}  // namespace

Json ParseJson(std::string_view text, const ErrorContext& where) {
  const auto refuse_deep = [](int depth, Json::parse_event_t event, Json&) {
    if ((event == Json::parse_event_t::object_start || event == Json::parse_event_t::array_start) &&
        depth >= kMaxJsonDepth) {
      throw InputError("JSON nested deeper than " + std::to_string(kMaxJsonDepth) + " levels");
    }
    return true;
  };
  try {
    return Json::parse(text.begin(), text.end(), refuse_deep);
  } catch (const InputError& error) {
    throw InputError(error.reason(), where);
  } catch (const Json::exception& error) {
    // Not only parse_error: a number too large for a double ("1e999") is an out_of_range.
    throw InputError("not valid JSON: " + ParserMessage(error), where);
  }
}

Json ReadJsonFile(const std::filesystem::path& path, int64_t max_bytes) {
  return ParseJson(ReadFile(path, max_bytes), {path.string()});
}

std::string DescribeJson(const Json& value, size_t max_chars) {
  if (max_chars < 8) max_chars = 8;
  std::string text;
  try {
    Describe(value, 0, max_chars, text);
  } catch (const std::exception&) {
    return "(a JSON value)";
  }
  if (text.size() > max_chars) text = Utf8Prefix(text, max_chars - 3) + "...";
  return text;
}

namespace {

// Length of the valid UTF-8 sequence that starts `text`, or 0. Strict as nlohmann's dump() is:
// no overlong forms, no surrogates, nothing above U+10FFFF.
size_t Utf8SequenceLength(std::string_view text) {
  const auto byte = [&](size_t i) { return static_cast<unsigned char>(text[i]); };
  const auto in = [&](size_t i, unsigned lo, unsigned hi) {
    return i < text.size() && byte(i) >= lo && byte(i) <= hi;
  };
  const unsigned lead = byte(0);
  if (lead < 0x80) return 1;
  if (lead >= 0xC2 && lead <= 0xDF) return in(1, 0x80, 0xBF) ? 2 : 0;
  if (lead >= 0xE0 && lead <= 0xEF) {
    const unsigned lo = lead == 0xE0 ? 0xA0 : 0x80;
    const unsigned hi = lead == 0xED ? 0x9F : 0xBF;
    return in(1, lo, hi) && in(2, 0x80, 0xBF) ? 3 : 0;
  }
  if (lead >= 0xF0 && lead <= 0xF4) {
    const unsigned lo = lead == 0xF0 ? 0x90 : 0x80;
    const unsigned hi = lead == 0xF4 ? 0x8F : 0xBF;
    return in(1, lo, hi) && in(2, 0x80, 0xBF) && in(3, 0x80, 0xBF) ? 4 : 0;
  }
  return 0;
}

}  // namespace

std::string Utf8ForJson(std::string_view bytes) {
  static constexpr char kHex[] = "0123456789ABCDEF";
  std::string text;
  text.reserve(bytes.size());
  for (size_t i = 0; i < bytes.size();) {
    const size_t length = Utf8SequenceLength(bytes.substr(i));
    if (length == 0) {
      const auto byte = static_cast<unsigned char>(bytes[i]);
      text += {'\\', 'x', kHex[byte >> 4], kHex[byte & 0xF]};
      ++i;
      continue;
    }
    if (bytes[i] == '\\' && i + 1 < bytes.size()) {
      const char next = bytes[i + 1];
      // Doubled only where a reader would otherwise take it for the start of an escape.
      if (next == 'x' || next == '\\' || Utf8SequenceLength(bytes.substr(i + 1)) == 0) {
        text += '\\';
      }
    }
    text.append(bytes.substr(i, length));
    i += length;
  }
  return text;
}

bool IsValidUtf8(std::string_view bytes) {
  for (size_t i = 0; i < bytes.size();) {
    const size_t length = Utf8SequenceLength(bytes.substr(i));
    if (length == 0) return false;
    i += length;
  }
  return true;
}

}  // namespace woc
