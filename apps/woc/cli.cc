#include "cli.h"

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <map>
#include <opencv2/core.hpp>
#include <optional>
#include <sstream>
#include <string_view>

#include "command.h"
#include "json_config.h"
#include "option_checks.h"

#include "woc/runtime/base/build_info.h"
#include "woc/runtime/base/error.h"
#include "woc/runtime/base/file_reading.h"
#include "woc/runtime/base/log.h"
#include "woc/runtime/base/threading.h"
#include "woc/toolkit/support/progress.h"

namespace woc::cli {
namespace {

constexpr char kFooter[] =
    "Common options of every command: -v/--verbose, -q/--quiet, --threads N, --config FILE.json\n"
    "(keys are long option names; command-line values win).\n"
    "Exit status: 0 success; 1 input or I/O error (a bad file, a bad value in --config FILE);\n"
    "2 usage error (a bad command-line value, named by its flag); 3 finished, but some items\n"
    "failed (the summary lists them); 130 interrupted by Ctrl-C, 143 by SIGTERM (finished work\n"
    "is kept).\n";

// One parsed command: its CLI11 app and the object that runs it.
struct Node {
  CLI::App* app = nullptr;
  std::unique_ptr<Command> command;
  std::vector<std::string> path;
};

struct FrontEnd {
  CLI::App root{"woc: warehouse obstacle classification toolkit", "woc"};
  std::shared_ptr<JsonConfig> config = std::make_shared<JsonConfig>();
  CommonOptions common;
  std::vector<Node> nodes;
};

// CLI11's own check of the file names neither the flag nor, for a missing file, the problem.
// CLI11 then opens the file itself, which would block on a FIFO, so anything but a regular file
// is refused here, and a file above the cap from its size, before a byte is read.
std::string ConfigFileProblem(const std::string& file) {
  std::error_code error;
  const std::filesystem::file_status status = std::filesystem::status(file, error);
  if (!std::filesystem::exists(status)) return "no such file";
  if (std::filesystem::is_directory(status)) return "a folder, not a JSON file";
  try {
    RequireRegularInputFile(file);
  } catch (const Error& failure) {
    return failure.reason();
  }
  const auto size = std::filesystem::file_size(file, error);
  if (!error && size > static_cast<uintmax_t>(kMaxSettingsFileBytes)) {
    return ExpectedFound("a file of at most " + std::to_string(kMaxSettingsFileBytes) + " bytes",
                         std::to_string(size) + " bytes");
  }
  return {};
}

void CheckConfigFile(const std::string& file) {
  const std::string problem = ConfigFileProblem(file);
  if (!problem.empty()) throw CLI::ValidationError("--config " + file, problem);
}

// The root's --config is hidden, so CLI11 would report a refusal under an empty name; an error
// that is not a ValidationError passes CLI11's validation as it is, naming the flag.
std::string CheckRootConfigFile(const std::string& file) {
  const std::string problem = ConfigFileProblem(file);
  if (!problem.empty()) throw CLI::ConversionError("--config " + file + ": " + problem);
  return {};
}

void AddCommonOptions(FrontEnd& front, CLI::App& app) {
  app.add_flag("-v,--verbose", front.common.verbose, "More detail; stack traces with errors");
  app.add_flag("-q,--quiet", front.common.quiet, "Only errors and warnings; no progress");
  app.add_option("--threads", front.common.threads, "Worker threads (0 = all cores)")
      ->check(Between(0, 4096, "a thread count % (0 = all cores)"))
      ->capture_default_str();
  // The root app reads the config file after parsing; this option tells it which file and
  // which command's options the keys set.
  app.add_option_function<std::string>(
         "--config",
         [&front, &app](const std::string& file) {
           CheckConfigFile(file);
           front.config->SetCommand(app);
           front.root.get_config_ptr()->add_result(file);
           // Known before the file is read, so errors while reading it can name it.
           front.common.config_file = file;
         },
         "Read options from a JSON file (keys = long option names)")
      ->type_name("FILE.json")
      ->configurable(false)
      ->trigger_on_parse();
}

// ---- Integer options ----
// CLI11 2.1 converts integers with strtoll/strtoull in base 0: a value beyond 64 bits is clamped
// (--seed 99999999999999999999 becomes 2^64 - 1), "-1" wraps around to 2^64 - 1 for an unsigned
// option, and "010" is octal. So every integer option gets one check before CLI11 converts it:
// decimal digits with an optional sign, within the range of the option's type.

// The values an integer type holds.
struct IntegerRange {
  int64_t min = 0;
  uint64_t max = 0;
};

IntegerRange RangeOfBits(int bits, bool is_signed) {
  if (!is_signed) return {0, bits == 64 ? UINT64_MAX : (uint64_t{1} << bits) - 1};
  const uint64_t max = (uint64_t{1} << (bits - 1)) - 1;
  return {-static_cast<int64_t>(max) - 1, max};
}

// CLI11 does not tell which type an option is bound to, but its conversion refuses a value that
// does not fit, so the widest range it accepts is the type's. A probe stores into the option's
// variable: this is asked only while a value of the option is checked, which CLI11 then stores
// (or the parse fails and nothing runs).
IntegerRange RangeOfOption(const CLI::Option& option, bool is_signed) {
  for (const int bits : {64, 32, 16}) {
    const IntegerRange range = RangeOfBits(bits, is_signed);
    if (option.get_callback()({std::to_string(range.max)})) return range;
  }
  return RangeOfBits(8, is_signed);
}

struct Decimal {
  bool negative = false;
  uint64_t magnitude = 0;
};

// Digits with an optional sign, up to 64 bits of them; nullopt for anything else ("0x10",
// "1e20", "2.5", "").
std::optional<Decimal> ParseDecimal(std::string_view text) {
  Decimal value;
  if (!text.empty() && (text[0] == '-' || text[0] == '+')) {
    value.negative = text[0] == '-';
    text.remove_prefix(1);
  }
  if (text.empty() || text.find_first_not_of("0123456789") != std::string_view::npos) {
    return std::nullopt;
  }
  const auto parsed = std::from_chars(text.data(), text.data() + text.size(), value.magnitude);
  if (parsed.ec != std::errc()) return std::nullopt;
  value.negative = value.negative && value.magnitude > 0;
  return value;
}

bool Fits(const Decimal& value, const IntegerRange& range) {
  if (!value.negative) return value.magnitude <= range.max;
  return range.min < 0 && value.magnitude - 1 <= static_cast<uint64_t>(-(range.min + 1));
}

// The check an integer option runs first (a CLI11 transform): refuses a value that does not fit
// the option's type, naming the range, and hands CLI11 the plain decimal text.
std::string CheckIntegerText(const CLI::Option& option, bool is_signed, std::string& text) {
  const std::optional<Decimal> value = ParseDecimal(text);
  // woc binds no integer narrower than 32 bits: only a larger value needs the option's range.
  if (!value || !Fits(*value, RangeOfBits(32, is_signed))) {
    const IntegerRange range = RangeOfOption(option, is_signed);
    if (!value || !Fits(*value, range)) {
      return ExpectedFound("a decimal integer from " + std::to_string(range.min) + " to " +
                               std::to_string(range.max),
                           DescribeValue(text));
    }
  }
  text = (value->negative ? "-" : "") + std::to_string(value->magnitude);
  return {};
}

void CheckIntegerOptions(CLI::App& app) {
  for (CLI::Option* option : app.get_options()) {
    const std::string type = option->get_type_name();
    const std::string base = type.substr(0, type.find(':'));  // Validators add ":<what>".
    if (base != "INT" && base != "UINT") continue;
    const bool is_signed = base == "INT";
    const auto check = [option, is_signed](std::string& text) {
      return CheckIntegerText(*option, is_signed, text);
    };
    option->transform(CLI::Validator(check, ""));
  }
}

// CLI11 converts floating-point values with strtold, which also reads "0x10" (as 16), "inf" and
// "nan": every such option accepts decimal text only. The check runs after the option's own,
// whose message names the rule ("a rate in [1, 1000] Hz") and which refuse such text too.
void CheckFloatOptions(CLI::App& app) {
  for (CLI::Option* option : app.get_options()) {
    const std::string type = option->get_type_name();
    if (type.substr(0, type.find(':')) != "FLOAT") continue;
    option->check(CLI::Validator(
        [](std::string& text) -> std::string {
          if (IsDecimalNumber(text)) return {};
          return ExpectedFound("a decimal number", DescribeValue(text));
        },
        ""));
  }
}

void AddCommand(FrontEnd& front, CLI::App& parent, const CommandSpec& spec,
                std::vector<std::string> path) {
  path.push_back(spec.name);
  CLI::App* app = parent.add_subcommand(spec.name, spec.summary);
  app->footer(kFooter);
  AddCommonOptions(front, *app);
  Node node{app, spec.make ? spec.make() : nullptr, path};
  if (node.command) node.command->Configure(*app);
  CheckIntegerOptions(*app);
  CheckFloatOptions(*app);
  if (!spec.children.empty()) app->require_subcommand(node.command ? 0 : 1, 1);
  front.nodes.push_back(std::move(node));
  for (const CommandSpec& child : spec.children) AddCommand(front, *app, child, path);
}

// The deepest command the command line selected.
Node* SelectedNode(FrontEnd& front) {
  Node* selected = nullptr;
  size_t depth = 0;
  for (Node& node : front.nodes) {
    if (node.app->parsed() && node.path.size() > depth) {
      selected = &node;
      depth = node.path.size();
    }
  }
  return selected;
}

std::string CommandName(const Node* node) {
  std::string name = "woc";
  if (node != nullptr) {
    for (const std::string& part : node->path) name += " " + part;
  }
  return name;
}

std::string CommandList(const std::vector<CommandSpec>& table) {
  std::string list;
  for (const CommandSpec& spec : table) list += (list.empty() ? "" : ", ") + spec.name;
  return list;
}

// CLI11 messages can span lines; a usage error is reported on one.
std::string OneLine(std::string text) {
  for (char& c : text) {
    if (c == '\n') c = ' ';
  }
  while (!text.empty() && text.back() == ' ') text.pop_back();
  return text;
}

// A message as the terminal gets it: CLI11 and library messages quote values as given, so each
// word that holds a control byte (an ESC would drive the terminal) or is very long (a 100 KB
// value) becomes DescribeValue's short printable excerpt. Paths and words of normal length
// stay as they are.
std::string Printable(std::string_view text) {
  constexpr size_t kLongestWord = 256;
  std::string result;
  size_t start = 0;
  while (start <= text.size()) {
    size_t end = text.find(' ', start);
    if (end == std::string_view::npos) end = text.size();
    const std::string_view word = text.substr(start, end - start);
    // A library's message may have lines of its own; every other control byte is the input's.
    const bool control = std::any_of(word.begin(), word.end(), [](char c) {
      return (static_cast<unsigned char>(c) < 0x20 && c != '\n') || c == 0x7f;
    });
    if (!control && word.size() <= kLongestWord) {
      result += word;
    } else if (word.size() >= 2 && word.front() == '"' && word.back() == '"') {
      result += DescribeValue(word.substr(1, word.size() - 2));  // Quoted once, not twice.
    } else {
      result += DescribeValue(word);
    }
    if (end < text.size()) result += ' ';
    start = end + 1;
  }
  return result;
}

// The --config file being read: the command's, or the one given before the command.
std::string ConfigFileName(FrontEnd& front) {
  if (!front.common.config_file.empty()) return front.common.config_file;
  const CLI::Option* config = front.root.get_config_ptr();
  return config != nullptr && config->count() > 0 ? config->as<std::string>() : std::string();
}

int ReportParseError(const std::vector<CommandSpec>& table, const std::vector<std::string>& args,
                     FrontEnd& front, const CLI::ParseError& error, std::ostream& out,
                     std::ostream& err) {
  if (error.get_exit_code() == static_cast<int>(CLI::ExitCodes::Success)) {
    // --help and --version.
    return front.root.exit(error, out, err);
  }
  const Node* node = SelectedNode(front);
  // JsonConfig reports what is wrong in the file: an input error, like any file's.
  if (dynamic_cast<const CLI::ConfigError*>(&error) != nullptr ||
      dynamic_cast<const CLI::FileError*>(&error) != nullptr) {
    err << CommandName(node) << ": error: --config " << Printable(ConfigFileName(front)) << ": "
        << Printable(OneLine(error.what())) << '\n';
    return kExitFailure;
  }
  std::string message = Printable(OneLine(error.what()));
  const bool word_given = args.size() > 1 && !args[1].empty() && args[1][0] != '-';
  if (node == nullptr && word_given) {
    message =
        "unknown command '" + DescribeValue(args[1]) + "' (commands: " + CommandList(table) + ")";
  }
  err << CommandName(node) << ": error: " << message << " (see '" << CommandName(node)
      << " --help')\n";
  return kExitUsage;
}

// The option of `node` that sets the options field `field` ("segmentation.max_range_m"), as
// Command::FlagsOfFields describes; a record that is already a flag ("--max-pixels") is that
// flag's option. Null when no option of the command sets it.
const CLI::Option* OptionForField(const Node& node, std::string field) {
  if (field.rfind("--", 0) == 0) return node.app->get_option_no_throw(field);
  field = field.substr(field.rfind('.') + 1);
  if (node.command) {
    const std::map<std::string, std::string> declared = node.command->FlagsOfFields();
    if (const auto it = declared.find(field); it != declared.end()) {
      return node.app->get_option_no_throw(it->second);
    }
  }
  std::replace(field.begin(), field.end(), '_', '-');
  std::vector<std::string> names = {field};
  for (const char* unit : {"-m", "-s", "-seconds", "-deg", "-px"}) {
    const std::string suffix = unit;
    if (field.size() > suffix.size() &&
        field.compare(field.size() - suffix.size(), suffix.size(), suffix) == 0) {
      names.push_back(field.substr(0, field.size() - suffix.size()));
    }
  }
  for (const std::string& name : names) {
    if (const CLI::Option* option = node.app->get_option_no_throw("--" + name)) return option;
  }
  return nullptr;
}

// The option whose value an options Check() refused: its error names the field as its record
// and has no file or line. Null for any other error.
const CLI::Option* RefusedOption(const Error& error, const Node& node) {
  const ErrorContext& context = error.context();
  if (!context.file.empty() || context.line != 0 || context.record.empty()) return nullptr;
  return OptionForField(node, context.record);
}

// True when `reason` quotes `value` as messages do: "5", '5', or "found 5" at its end.
bool Quotes(const std::string& reason, const std::string& value) {
  if (value.empty()) return false;
  const std::string found = "found " + value;
  return reason.find('"' + value + '"') != std::string::npos ||
         reason.find('\'' + value + '\'') != std::string::npos ||
         (reason.size() >= found.size() &&
          reason.compare(reason.size() - found.size(), found.size(), found) == 0);
}

// For an error that names no file, line or field: the one option that the --config file set
// and whose value the message quotes (a recipe the model lacks, a layer hog does not have), so
// the file and key are named. Null when no option or more than one fits.
const CLI::Option* ConfigOptionQuoted(FrontEnd& front, const Node& node, const Error& error) {
  const ErrorContext& context = error.context();
  if (!context.file.empty() || context.line != 0 || !context.record.empty()) return nullptr;
  // An option given on the command line whose value the message quotes too makes it unclear.
  const CLI::Option* quoted = nullptr;
  for (const CLI::Option* option : node.app->get_options()) {
    if (option->count() == 0) continue;
    const auto& values = option->results();
    const bool quotes = std::any_of(values.begin(), values.end(), [&](const std::string& value) {
      return Quotes(error.reason(), value);
    });
    if (!quotes) continue;
    if (quoted != nullptr || !front.config->KeyThatSet(*option)) return nullptr;
    quoted = option;
  }
  return quoted;
}

// One rule for every value a Check() refuses: from the command line it is a usage error naming
// the flag (exit 2), from --config an input error naming the file and key (exit 1), whichever
// kind of error the library threw. Other errors keep their kind: UsageError 2, the rest 1.
int ReportError(FrontEnd& front, const Node& node, const Error& error, std::ostream& err) {
  const std::string name = CommandName(&node);
  const CLI::Option* option = RefusedOption(error, node);
  if (option == nullptr) option = ConfigOptionQuoted(front, node, error);
  const std::optional<std::string> key =
      option != nullptr ? front.config->KeyThatSet(*option) : std::nullopt;
  if (key) {
    err << name << ": error: --config " << Printable(ConfigFileName(front)) << ": key '"
        << DescribeValue(*key) << "': " << Printable(error.reason()) << '\n';
    return kExitFailure;
  }
  if (option != nullptr || dynamic_cast<const UsageError*>(&error) != nullptr) {
    const std::string text =
        option != nullptr ? option->get_name() + ": " + error.reason() : std::string(error.what());
    err << name << ": error: " << Printable(text) << " (see '" << name << " --help')\n";
    return kExitUsage;
  }
  err << name << ": error: " << Printable(error.what()) << '\n';
  if (front.common.verbose) err << "stack where the error was raised:\n" << error.Backtrace();
  return kExitFailure;
}

// Any exception a command let out, as a message and an exit status.
int ReportException(FrontEnd& front,
                    const Node& node,
                    const std::exception& error,
                    std::ostream& err) {
  if (const auto* woc_error = dynamic_cast<const Error*>(&error)) {
    return ReportError(front, node, *woc_error, err);
  }
  const std::string name = CommandName(&node);
  if (dynamic_cast<const cv::Exception*>(&error) != nullptr) {
    err << name << ": error: OpenCV: " << Printable(OneLine(error.what())) << '\n';
  } else {
    err << name << ": error: " << Printable(error.what()) << '\n';
  }
  return kExitFailure;
}

// 128 + the signal, as a shell reports a command the signal ended: the command stopped at a
// safe point and kept what it had finished.
int InterruptedExitCode() {
  const int signal = InterruptSignal();
  return signal != 0 ? 128 + signal : kExitInterrupted;
}

int RunSelected(FrontEnd& front, Node& node, std::ostream& out, std::ostream& err,
                bool err_is_terminal) {
  const CommonOptions& common = front.common;
  SetLogLevel(common.verbose ? LogLevel::kDebug
                             : (common.quiet ? LogLevel::kWarning : LogLevel::kInfo));
  SetLibraryThreadCount(common.threads);
  Console console(out, err, err_is_terminal, common);
  const std::string name = CommandName(&node);
  try {
    if (!node.command) {
      err << name << ": error: a subcommand is required (see '" << name << " --help')\n";
      return kExitUsage;
    }
    const int code = node.command->Run(console);
    if (!InterruptToken().IsCancelled()) return code;
    // Asked to stop, it finished anyway; the status still says so, so that `woc ... && next`
    // does not go on.
    err << name << ": interrupted after the work had finished\n";
    return InterruptedExitCode();
  } catch (const CancelledError& error) {
    err << name << ": " << error.what() << '\n';
    return InterruptedExitCode();
  } catch (const std::exception& error) {
    // A signal ends a blocking system call (EINTR), which surfaces as whatever error the step
    // makes of it: the stop was asked for, and the status says so.
    if (InterruptToken().IsCancelled()) {
      err << name << ": interrupted (" << Printable(OneLine(error.what())) << ")\n";
      return InterruptedExitCode();
    }
    return ReportException(front, node, error, err);
  } catch (...) {
    err << name << ": error: unknown exception\n";
    return kExitFailure;
  }
}

// A command's stdout may go to a full disk or a closed pipe: what it printed is then lost, and
// a success status would hide that. The stream is flushed and checked once, at the end.
int CheckOutputWritten(const std::string& name, int code, std::ostream& out, std::ostream& err) {
  errno = 0;
  out.flush();
  if (out) return code;
  const int saved = errno;
  err << name << ": error: cannot write to standard output"
      << (saved != 0 ? std::string(": ") + std::strerror(saved) : std::string()) << '\n';
  return code == kExitSuccess || code == kExitPartialFailure ? kExitFailure : code;
}

}  // namespace

void Console::Status(std::string_view message) {
  if (!common_.quiet) err_ << message << '\n';
}

std::unique_ptr<ProgressReporter> Console::MakeProgress() {
  class Silent : public ProgressReporter {
   public:
    void Start(std::string_view, size_t) override {}
    void Advance(size_t) override {}
    void Finish() override {}
  };
  if (common_.quiet) return std::make_unique<Silent>();
  ConsoleProgress::Options options;
  options.terminal = err_is_terminal_;
  return std::make_unique<ConsoleProgress>(err_, options);
}

int RunWoc(const std::vector<std::string>& args, std::ostream& out, std::ostream& err,
           bool err_is_terminal) {
  return RunWoc(CommandTable(), args, out, err, err_is_terminal);
}

int RunWoc(const std::vector<CommandSpec>& table, const std::vector<std::string>& args,
           std::ostream& out, std::ostream& err, bool err_is_terminal) {
  try {
    FrontEnd front;
    const BuildInfo& build = GetBuildInfo();
    front.root.set_version_flag("--version", "woc " + build.version + " (" + build.git_commit + ")");
    front.root.footer("Run 'woc <command> --help' for the options of a command.\n" +
                      std::string(kFooter));
    front.root.require_subcommand(1, 1);
    front.root.config_formatter(front.config);
    front.config->SetCommand(front.root);  // Until --config after a command names another.
    front.root.allow_config_extras(CLI::config_extras_mode::error);
    front.root.set_config("--config", "", "Read options from a JSON file")
        ->group("")  // Hidden: users pass --config after the command.
        ->check(CLI::Validator(CheckRootConfigFile, ""));
    for (const CommandSpec& spec : table) AddCommand(front, front.root, spec, {});

    std::vector<std::string> reversed(args.rbegin(), args.rend());
    if (!reversed.empty()) reversed.pop_back();  // The program name.
    try {
      front.root.parse(reversed);
    } catch (const CLI::ParseError& error) {
      return ReportParseError(table, args, front, error, out, err);
    }
    if (const auto* config = front.root.get_config_ptr(); config->count() > 0) {
      front.common.config_file = config->as<std::string>();
    }
    Node* node = SelectedNode(front);
    if (node == nullptr) {
      err << "woc: error: no command given (commands: " << CommandList(table) << ")\n";
      return kExitUsage;
    }
    const int code = RunSelected(front, *node, out, err, err_is_terminal);
    return CheckOutputWritten(CommandName(node), code, out, err);
  } catch (const std::exception& error) {
    err << "woc: error: " << error.what() << '\n';
    return kExitFailure;
  }
}

}  // namespace woc::cli
