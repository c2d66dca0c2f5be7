#include "woc/toolkit/support/system_info.h"

#include <curl/curl.h>
#include <svm.h>

#include <H5Cpp.h>
#include <pugixml.hpp>
#include <sstream>

#include "woc/runtime/system_info.h"

namespace woc {
namespace {

std::string Hdf5Version() {
  unsigned major = 0, minor = 0, release = 0;
  H5get_libversion(&major, &minor, &release);
  return std::to_string(major) + "." + std::to_string(minor) + "." + std::to_string(release);
}

std::string LibsvmVersion() {
  // libsvm_version is the library's own number (e.g. 324), so it tells what was linked, not
  // only which header was compiled against.
  return std::to_string(libsvm_version / 100) + "." + std::to_string(libsvm_version % 100);
}

std::string CurlVersion() {
  const curl_version_info_data* data = curl_version_info(CURLVERSION_NOW);
  std::string text = data->version;
  if (data->ssl_version != nullptr) text += std::string(" (") + data->ssl_version + ")";
  return text;
}

void PrintScalar(std::ostringstream& out, const nlohmann::json& value) {
  if (value.is_string()) {
    out << value.get<std::string>();
  } else {
    out << value.dump();
  }
}

}  // namespace

nlohmann::json DescribeToolkit() {
  nlohmann::json info = DescribeRuntime();
  info["libraries"]["hdf5"] = Hdf5Version();
  info["libraries"]["libsvm"] = LibsvmVersion();
  info["libraries"]["libcurl"] = CurlVersion();
  info["libraries"]["pugixml"] = std::to_string(PUGIXML_VERSION / 1000) + "." +
                                 std::to_string(PUGIXML_VERSION % 1000 / 10);
  return info;
}

std::string FormatSystemInfo(const nlohmann::json& info) {
  std::ostringstream out;
  for (const auto& [section, entries] : info.items()) {
    out << section << ":\n";
    for (const auto& [key, value] : entries.items()) {
      out << "  " << key << ": ";
      if (value.is_array()) {
        bool first = true;
        for (const auto& element : value) {
          if (!first) out << ", ";
          first = false;
          if (element.is_object()) {
            bool first_field = true;
            for (const auto& [field, field_value] : element.items()) {
              out << (first_field ? "" : "/");
              first_field = false;
              (void)field;
              PrintScalar(out, field_value);
            }
          } else {
            PrintScalar(out, element);
          }
        }
      } else {
        PrintScalar(out, value);
      }
      out << '\n';
    }
  }
  return out.str();
}

}  // namespace woc
