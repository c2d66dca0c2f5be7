// The runtime's description (DescribeRuntime) plus the offline libraries: HDF5, libsvm,
// libcurl, pugixml.
#pragma once

#include <nlohmann/json.hpp>
#include <string>

namespace woc {

nlohmann::json DescribeToolkit();

// Human-readable text of a DescribeToolkit() result, the way `woc info` prints it.
std::string FormatSystemInfo(const nlohmann::json& info);

}  // namespace woc
