#include "cli.h"

#include <opencv2/core.hpp>
#include <sstream>

#include "command.h"
#include "json_config.h"
#include "woc/runtime/build_info.h"
#include "woc/runtime/error.h"
#include "woc/runtime/log.h"
#include "woc/runtime/threading.h"

namespace woc::cli {
namespace {

constexpr char kFooter[] =
    "Common options of every command: -v/--verbose, -q/--quiet, --threads N, --config FILE.json\n"
    "(keys are long option names; command-line values win). Exit status: 0 success, 1 failure,\n"
    "2 usage error, 3 batch finished with some items failed.\n";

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

void AddCommonOptions(FrontEnd& front, CLI::App& app, const std::vector<std::string>& path) {
  app.add_flag("-v,--verbose", front.common.verbose, "More detail; stack traces with errors");
  app.add_flag("-q,--quiet", front.common.quiet, "Only errors and warnings; no progress");
  app.add_option("--threads", front.common.threads, "Worker threads (0 = all cores)")
      ->check(CLI::Range(0, 4096))
      ->capture_default_str();
  // The root app reads the config file after parsing; this option tells it which file and
  // which command's options the keys belong to.
  app.add_option_function<std::string>(
         "--config",
         [&front, path](const std::string& file) {
           front.config->SetCommandPath(path);
           front.root.get_config_ptr()->add_result(file);
           // Known before the file is read, so errors while reading it can name it.
           front.common.config_file = file;
         },
         "Read options from a JSON file (keys = long option names)")
      ->type_name("FILE.json")
      ->configurable(false)
      ->trigger_on_parse();
}

void AddCommand(FrontEnd& front, CLI::App& parent, const CommandSpec& spec,
                std::vector<std::string> path) {
  path.push_back(spec.name);
  CLI::App* app = parent.add_subcommand(spec.name, spec.summary);
  app->footer(kFooter);
  AddCommonOptions(front, *app, path);
  Node node{app, spec.make ? spec.make() : nullptr, path};
  if (node.command) node.command->Configure(*app);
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

int ReportParseError(const std::vector<CommandSpec>& table, const std::vector<std::string>& args,
                     FrontEnd& front, const CLI::ParseError& error, std::ostream& out,
                     std::ostream& err) {
  if (error.get_exit_code() == static_cast<int>(CLI::ExitCodes::Success)) {
    // --help and --version.
    return front.root.exit(error, out, err);
  }
  const Node* node = SelectedNode(front);
  std::string message = OneLine(error.what());
  const bool word_given = args.size() > 1 && !args[1].empty() && args[1][0] != '-';
  if (node == nullptr && word_given) {
    message = "unknown command '" + args[1] + "' (commands: " + CommandList(table) + ")";
  } else if (dynamic_cast<const CLI::ConfigError*>(&error) != nullptr ||
             (dynamic_cast<const CLI::FileError*>(&error) != nullptr &&
              !front.common.config_file.empty())) {
    // CLI11 words an unknown key as "INI was not able to parse <command>.<key>".
    const std::string cli11_unknown = "INI was not able to parse ";
    if (message.rfind(cli11_unknown, 0) == 0) {
      std::string key = message.substr(cli11_unknown.size());
      key = key.substr(key.rfind('.') == std::string::npos ? 0 : key.rfind('.') + 1);
      message = "unknown key '" + key + "': keys are the command's long option names";
    }
    message = "--config " + front.common.config_file + ": " + message;
  } else if (!front.common.config_file.empty()) {
    // The value may come from the file as well as from the command line.
    message += " (from the command line or --config " + front.common.config_file + ")";
  }
  // CLI::NonNegativeNumber words its range with the largest double.
  const std::string huge_range = " not in range 0.000000 to 1797";
  if (const size_t at = message.find(huge_range); at != std::string::npos) {
    const size_t end = message.find(' ', at + huge_range.size());
    message.replace(at, end == std::string::npos ? std::string::npos : end - at,
                    ": expected a number >= 0");
  }
  err << CommandName(node) << ": error: " << message << " (see '" << CommandName(node)
      << " --help')\n";
  return kExitUsage;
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
    return node.command->Run(console);
  } catch (const UsageError& error) {
    err << name << ": error: " << error.what() << " (see '" << name << " --help')\n";
    return kExitUsage;
  } catch (const Error& error) {
    err << name << ": error: " << error.what() << '\n';
    if (common.verbose) err << "stack where the error was raised:\n" << error.Backtrace();
    return kExitFailure;
  } catch (const cv::Exception& error) {
    err << name << ": error: OpenCV: " << OneLine(error.what()) << '\n';
    return kExitFailure;
  } catch (const std::exception& error) {
    err << name << ": error: " << error.what() << '\n';
    return kExitFailure;
  } catch (...) {
    err << name << ": error: unknown exception\n";
    return kExitFailure;
  }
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
    front.root.allow_config_extras(CLI::config_extras_mode::error);
    front.root.set_config("--config", "", "Read options from a JSON file")
        ->group("")  // Hidden: users pass --config after the command.
        ->check(CLI::ExistingFile);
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
    return RunSelected(front, *node, out, err, err_is_terminal);
  } catch (const std::exception& error) {
    err << "woc: error: " << error.what() << '\n';
    return kExitFailure;
  }
}

}  // namespace woc::cli
