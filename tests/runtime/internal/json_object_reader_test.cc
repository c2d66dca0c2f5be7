#include "woc/internal/json_object_reader.h"

#include <cstdint>
#include <functional>
#include <gtest/gtest.h>
#include <limits>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <vector>

#include "woc/runtime/base/error.h"
#include "woc/runtime/base/json_input.h"

namespace woc::internal {
namespace {

using Json = nlohmann::json;

enum class Shape { kBox, kCylinder, kCone };

constexpr EnumNames<Shape, 3> kShapeNames{
    {{Shape::kBox, "box"}, {Shape::kCylinder, "cylinder"}, {Shape::kCone, "cone"}}};

// The InputError an action throws; fails the test when it throws nothing.
InputError ErrorOf(const std::function<void()>& action) {
  try {
    action();
  } catch (const InputError& error) {
    return error;
  }
  ADD_FAILURE() << "no InputError";
  return InputError("(none)");
}

// One value of each JSON kind, for the getters to refuse.
const Json kValues = Json::parse(
    R"({"text": "abc", "count": 7, "negative": -3, "real": 2.5, "flag": true,
        "list": [1, 2], "nested": {"inner": 1}, "nothing": null})");

// Each getter is given every kind of value: it returns the one kind it reads and refuses each of
// the others with the file, the key path and what was expected.
TEST(JsonObjectReaderTest, EachGetterAcceptsItsTypeAndRefusesTheOthersNamingFileAndKey) {
  const ObjectReader reader(kValues, {"parts.json", 0, "part"});
  struct Getter {
    std::string name;
    std::set<std::string> accepts;  // The keys of kValues it reads (an integer is a number too).
    std::string expected;           // How its error says what it wanted.
    std::function<void(const std::string&)> read;
  };
  const std::vector<Getter> getters = {
      {"String", {"text"}, "expected a string",
       [&](const std::string& k) { reader.String(k, true); }},
      {"Integer", {"count", "negative"}, "expected an integer",
       [&](const std::string& k) { reader.Integer(k); }},
      {"Number", {"real", "count", "negative"}, "expected a finite number",
       [&](const std::string& k) { reader.Number(k); }},
      {"Boolean", {"flag"}, "expected true or false",
       [&](const std::string& k) { reader.Boolean(k); }},
      {"Array", {"list"}, "expected an array", [&](const std::string& k) { reader.Array(k); }},
      {"Object", {"nested"}, "expected an object", [&](const std::string& k) { reader.Object(k); }},
  };
  for (const Getter& getter : getters) {
    for (const auto& item : kValues.items()) {
      const std::string& key = item.key();
      const bool accepted = getter.accepts.count(key) > 0;
      if (accepted) {
        EXPECT_NO_THROW(getter.read(key)) << getter.name << " " << key;
        continue;
      }
      const InputError error = ErrorOf([&] { getter.read(key); });
      EXPECT_EQ(error.context().file, "parts.json") << getter.name << " " << key;
      EXPECT_EQ(error.context().record, "part." + key) << getter.name << " " << key;
      EXPECT_EQ(error.reason().rfind(getter.expected + ", found ", 0), 0u)
          << getter.name << " " << key << ": " << error.what();
    }
  }
}

TEST(JsonObjectReaderTest, GettersReturnTheValues) {
  const ObjectReader reader(kValues, {"parts.json"});
  EXPECT_EQ(reader.String("text", true), "abc");
  EXPECT_EQ(reader.Integer("count"), 7);
  EXPECT_EQ(reader.Integer("negative", -3, -3), -3);
  EXPECT_DOUBLE_EQ(reader.Number("real"), 2.5);
  EXPECT_DOUBLE_EQ(reader.Number("count"), 7.0);
  EXPECT_TRUE(reader.Boolean("flag"));
  EXPECT_EQ(reader.Array("list").size(), 2u);
  const ObjectReader nested = reader.Object("nested", {"inner"});
  EXPECT_EQ(nested.key(), "nested");
  EXPECT_EQ(nested.source(), "parts.json");
  EXPECT_EQ(nested.Integer("inner", 1, 1), 1);
  EXPECT_EQ(nested.Child("inner"), "nested.inner");
  EXPECT_EQ(reader.Child("text"), "text");  // No leading dot at the top.
}

TEST(JsonObjectReaderTest, TheFoundTextQuotesTheValue) {
  const ObjectReader reader(kValues, {"parts.json"});
  EXPECT_EQ(ErrorOf([&] { reader.String("count", true); }).reason(),
            "expected a string, found an integer 7");
  EXPECT_EQ(ErrorOf([&] { reader.Integer("real"); }).reason(),
            "expected an integer, found a number 2.5");
  EXPECT_EQ(ErrorOf([&] { reader.Boolean("text"); }).reason(),
            "expected true or false, found a string \"abc\"");
  EXPECT_EQ(ErrorOf([&] { reader.Object("list"); }).reason(), "expected an object, found an array");
}

TEST(JsonObjectReaderTest, MissingKeysAreNamedWithTheirPathAndLine) {
  const Json json = Json::parse(R"({"input": {"width": 3}})");
  const ObjectReader reader(json, {"model.json", 12, ""});
  const ObjectReader input = reader.Object("input");
  for (const auto& read : std::vector<std::function<void()>>{
           [&] { input.Required("height"); },
           [&] { input.String("height", true); },
           [&] { input.Integer("height"); },
           [&] { input.Number("height"); },
           [&] { input.Boolean("height"); },
           [&] { input.Array("height"); },
           [&] { input.Object("height"); },
           [&] { input.ParseEnum("height", kShapeNames, "a shape"); }}) {
    const InputError error = ErrorOf(read);
    EXPECT_EQ(error.reason(), "missing key") << error.what();
    EXPECT_EQ(error.context().file, "model.json");
    EXPECT_EQ(error.context().line, 12);
    EXPECT_EQ(error.context().record, "input.height");
  }
  EXPECT_EQ(std::string(ErrorOf([&] { reader.Object("output"); }).what()),
            "model.json:12: output: missing key");
}

TEST(JsonObjectReaderTest, OptionalKeys) {
  const Json json = Json::parse(R"({"name": "a", "note": 5})");
  const ObjectReader reader(json, {"f.json"});
  EXPECT_TRUE(reader.Has("name"));
  EXPECT_FALSE(reader.Has("summary"));
  EXPECT_EQ(reader.String("summary", false), "");
  EXPECT_EQ(reader.String("name", false), "a");
  // Optional means it may be absent, not that it may hold anything.
  EXPECT_EQ(ErrorOf([&] { reader.String("note", false); }).context().record, "note");
}

TEST(JsonObjectReaderTest, AClosedObjectRefusesUnknownKeysListingTheValidOnes) {
  const Json json = Json::parse(R"({"layer": {"name": "fc7", "pooling": "none", "dimenson": 4}})");
  const ObjectReader top(json, {"m.json"});
  const InputError error = ErrorOf([&] { top.Object("layer", {"name", "pooling", "dimension"}); });
  EXPECT_EQ(error.context().record, "layer.dimenson");
  EXPECT_EQ(error.reason(), "unknown key (valid keys here: name, pooling, dimension)");
  // An open reader takes the same object.
  EXPECT_EQ(top.Object("layer").String("name", true), "fc7");
  EXPECT_NO_THROW(ObjectReader(json, {"m.json"}, {"layer"}));
}

TEST(JsonObjectReaderTest, ANonObjectIsRefusedAtItsOwnKey) {
  for (const char* text : {"[]", "3", "\"x\"", "null", "true"}) {
    const Json json = Json::parse(text);
    const InputError error = ErrorOf([&] { ObjectReader(json, {"f.json", 0, "files[2]"}); });
    EXPECT_EQ(error.context().record, "files[2]") << text;
    EXPECT_EQ(error.reason().rfind("expected an object, found ", 0), 0u) << error.what();
  }
}

TEST(JsonObjectReaderTest, IntegersOutsideTheirRangeAreRefusedWithTheRangeAndTheValue) {
  const Json json = Json::parse(
      R"({"zero": 0, "big": 9223372036854775807, "huge": 18446744073709551615,
          "low": -9223372036854775808, "beyond": 18446744073709551616, "exponent": 1e3})");
  const ObjectReader reader(json, {"f.json"});
  EXPECT_EQ(ErrorOf([&] { reader.Integer("zero", 1, 8192); }).reason(),
            "expected an integer in [1, 8192], found 0");
  EXPECT_EQ(reader.Integer("big"), std::numeric_limits<int64_t>::max());
  EXPECT_EQ(reader.Integer("low"), std::numeric_limits<int64_t>::min());
  // Above int64's maximum: refused, never wrapped to a negative number that a range allows.
  EXPECT_EQ(ErrorOf([&] { reader.Integer("huge", -10, 10); }).reason(),
            "expected an integer in [-10, 10], found 18446744073709551615");
  EXPECT_NE(ErrorOf([&] { reader.Integer("huge"); }).reason().find("18446744073709551615"),
            std::string::npos);
  EXPECT_EQ(ErrorOf([&] { reader.Integer("big", -5, -1); }).reason(),
            "expected an integer in [-5, -1], found 9223372036854775807");
  EXPECT_EQ(ErrorOf([&] { reader.Integer("low", 0, 5); }).context().record, "low");
  EXPECT_EQ(reader.Integer("zero", 0, 0), 0);
  // Beyond uint64 the parser keeps a double: not an integer.
  EXPECT_EQ(ErrorOf([&] { reader.Integer("beyond"); })
                .reason()
                .rfind("expected an integer, found a number", 0),
            0u);
  EXPECT_THROW(reader.Integer("exponent"), InputError);
}

TEST(JsonObjectReaderTest, NumbersMustBeFinite) {
  Json json = Json::object();
  json["nan"] = std::numeric_limits<double>::quiet_NaN();
  json["inf"] = std::numeric_limits<double>::infinity();
  json["list"] = {1.5, "x"};
  const ObjectReader reader(json, {"f.json", 0, "plane"});
  EXPECT_EQ(ErrorOf([&] { reader.Number("nan"); }).context().record, "plane.nan");
  EXPECT_EQ(ErrorOf([&] { reader.Number("inf"); }).context().record, "plane.inf");
  EXPECT_DOUBLE_EQ(reader.NumberAt(json["list"][0], "plane.list[0]"), 1.5);
  const InputError error = ErrorOf([&] { reader.NumberAt(json["list"][1], "plane.list[1]"); });
  EXPECT_EQ(error.context().record, "plane.list[1]");
  EXPECT_EQ(error.reason(), "expected a finite number, found a string \"x\"");
}

TEST(JsonObjectReaderTest, EnumTablesGoBothWays) {
  for (const Shape shape : {Shape::kBox, Shape::kCylinder, Shape::kCone}) {
    EXPECT_EQ(kShapeNames.Parse(kShapeNames.Name(shape), "a shape"), shape);
  }
  EXPECT_EQ(kShapeNames.Name(Shape::kCylinder), "cylinder");
  EXPECT_EQ(kShapeNames.Name(static_cast<Shape>(9)), "?");
  EXPECT_EQ(kShapeNames.ValidList(), "box | cylinder | cone");
  const InputError error = ErrorOf([] { kShapeNames.Parse("Box", "a shape"); });
  EXPECT_EQ(error.reason(), "expected a shape (box | cylinder | cone), found \"Box\"");
}

TEST(JsonObjectReaderTest, ParseEnumNamesTheKeyAndListsTheAllowedNames) {
  const Json json = Json::parse(R"({"part": {"shape": "sphere", "other": "cone", "n": 1}})");
  const ObjectReader part = ObjectReader(json, {"s.json"}).Object("part");
  EXPECT_EQ(part.ParseEnum("other", kShapeNames, "a shape"), Shape::kCone);
  const InputError error = ErrorOf([&] { part.ParseEnum("shape", kShapeNames, "a shape"); });
  EXPECT_EQ(std::string(error.what()),
            "s.json: part.shape: expected a shape (box | cylinder | cone), found \"sphere\"");
  EXPECT_EQ(ErrorOf([&] { part.ParseEnum("n", kShapeNames, "a shape"); }).reason(),
            "expected a string, found an integer 1");
}

TEST(JsonObjectReaderTest, FailAndWhereKeepTheFileAndLine) {
  const Json json = Json::object();
  const ObjectReader reader(json, {"c.json", 4, "depth"});
  const ErrorContext where = reader.Where("depth.fx");
  EXPECT_EQ(where.file, "c.json");
  EXPECT_EQ(where.line, 4);
  EXPECT_EQ(where.record, "depth.fx");
  EXPECT_EQ(std::string(ErrorOf([&] { reader.Fail("depth.fy", "too small"); }).what()),
            "c.json:4: depth.fy: too small");
}

TEST(JsonObjectReaderTest, TypeNames) {
  EXPECT_EQ(JsonTypeName(Json::parse("{}")), "an object");
  EXPECT_EQ(JsonTypeName(Json::parse("[]")), "an array");
  EXPECT_EQ(JsonTypeName(Json::parse("\"\"")), "a string");
  EXPECT_EQ(JsonTypeName(Json::parse("false")), "a boolean");
  EXPECT_EQ(JsonTypeName(Json::parse("-1")), "an integer");
  EXPECT_EQ(JsonTypeName(Json::parse("1")), "an integer");
  EXPECT_EQ(JsonTypeName(Json::parse("1.0")), "a number");
  EXPECT_EQ(JsonTypeName(Json::parse("null")), "null");
}

}  // namespace
}  // namespace woc::internal
