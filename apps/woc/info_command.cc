// woc info: what a bug report needs first.
#include <CLI/Version.hpp>

#include "command.h"
#include "woc/toolkit/support/system_info.h"

namespace woc::cli {
namespace {

class InfoCommand : public Command {
 public:
  void Configure(CLI::App& app) override {
    app.add_flag("--json", json_, "Print the information as JSON");
  }

  int Run(Console& console) override {
    nlohmann::json info = DescribeToolkit();
    info["libraries"]["cli11"] = CLI11_VERSION;
    if (json_) {
      console.out() << info.dump(2) << '\n';
    } else {
      console.out() << FormatSystemInfo(info);
    }
    return kExitSuccess;
  }

 private:
  bool json_ = false;
};

}  // namespace

std::unique_ptr<Command> MakeInfoCommand() { return std::make_unique<InfoCommand>(); }

}  // namespace woc::cli
