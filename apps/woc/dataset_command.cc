// woc dataset check | import | fetch | review: manifests of public images, and the datasets
// built from them.
#include <algorithm>
#include <filesystem>
#include <iostream>

#include "command.h"
#include "option_checks.h"
#include "shared_options.h"

#include "woc/runtime/base/error.h"
#include "woc/toolkit/dataset/dataset_build.h"
#include "woc/toolkit/dataset/dataset_review.h"
#include "woc/toolkit/dataset/importers.h"
#include "woc/toolkit/dataset/manifest.h"

namespace woc::cli {
namespace {

class DatasetCheckCommand : public Command {
 public:
  void Configure(CLI::App& app) override {
    app.add_option("manifests", manifests_, "Manifest files (JSON Lines) to validate")
        ->required()
        ->check(CLI::ExistingFile);
  }

  int Run(Console& console) override {
    for (const std::string& path : manifests_) {
      const Manifest manifest = ReadManifest(path);
      const ManifestCheckSummary summary = SummarizeManifest(manifest);
      console.out() << path << ": " << summary.records << " records, " << summary.rejected
                    << " rejected, " << summary.without_license << " without licence, "
                    << summary.without_sha256 << " without SHA-256\n  classes:";
      for (const auto& [name, count] : summary.records_per_class) {
        console.out() << ' ' << name << '=' << count;
      }
      console.out() << "\n  sources:";
      for (const auto& [name, count] : summary.records_per_source) {
        console.out() << ' ' << name << '=' << count;
      }
      console.out() << '\n';
    }
    return kExitSuccess;
  }

 private:
  std::vector<std::string> manifests_;
};

class DatasetImportCommand : public Command {
 public:
  void Configure(CLI::App& app) override {
    app.add_option("--from", format_, "Input format")
        ->required()
        ->check(OneOf({"imagenet-urls", "imagenet-local", "inria", "bing", "urls", "folder"}));
    app.add_option("inputs", inputs_,
                   "Input files or folders: an ImageNet URL list, synset folder or tar, the "
                   "INRIAPerson root, saved Bing responses, a URL list, or a folder")
        ->required();
    app.add_option("--class", class_name_, "Class the records get (default per format: "
                                           "imagenet forklift, inria human)");
    app.add_option("--wnid", imagenet_.wnids, "ImageNet synsets to keep (repeatable)");
    app.add_option("--boxes", imagenet_.boxes_dir, "Folder of ImageNet bounding-box XML files");
    app.add_flag("--boxes-only", imagenet_.boxes_only, "Keep only ImageNet images with a box");
    app.add_option("--license", license_, "Licence text for the records (default per format)");
    app.add_option("--out", out_, "Manifest to write (JSON Lines)")
        ->required()
        ->check(NotEmpty("a manifest file to write"))
        ->check(OutputFile());
  }

  int Run(Console& console) override {
    const std::vector<std::filesystem::path> inputs(inputs_.begin(), inputs_.end());
    CheckImportOutput(inputs, {}, out_);  // Before the work, for the plain mistake.
    ImportResult result;
    if (format_ == "imagenet-urls" || format_ == "imagenet-local") {
      if (!class_name_.empty()) imagenet_.class_name = class_name_;
      if (!license_.empty()) imagenet_.license = license_;
      for (const std::string& input : inputs_) {
        result.Append(format_ == "imagenet-urls" ? ImportImageNetUrls(input, imagenet_)
                                                 : ImportImageNetLocal(input, imagenet_));
      }
    } else if (format_ == "inria") {
      InriaImportOptions options;
      if (!class_name_.empty()) options.class_name = class_name_;
      if (!license_.empty()) options.license = license_;
      for (const std::string& input : inputs_) result.Append(ImportInria(input, options));
    } else if (format_ == "bing") {
      BingImportOptions options;
      options.class_name = RequireClass();
      if (!license_.empty()) options.license = license_;
      result = ImportBingResponses({inputs_.begin(), inputs_.end()}, options);
    } else {
      PlainImportOptions options;
      options.class_name = RequireClass();
      // A URL list says nothing of where its images came from: "web", not one of the paper's.
      options.source = format_ == "urls" ? ImageSource::kWeb : ImageSource::kLocal;
      options.license = license_;
      for (const std::string& input : inputs_) {
        result.Append(format_ == "urls" ? ImportUrlList(input, options)
                                        : ImportFolder(input, options));
      }
    }
    CheckImportOutput(inputs, result.records, out_);
    WriteManifest(out_, result.records);
    console.out() << "wrote " << result.records.size() << " records to " << out_ << "; skipped "
                  << result.skipped.size() << '\n';
    const size_t outside = CountPathsOutside(result.records);
    if (outside > 0) {
      console.out() << "note: " << outside << " records name files outside the manifest's folder; "
                    << "`woc dataset fetch` reads them only with --allow-outside-paths\n";
    }
    constexpr size_t kShown = 20;
    for (size_t i = 0; i < result.skipped.size() && i < kShown; ++i) {
      console.out() << "  skipped " << result.skipped[i].where << ": "
                    << result.skipped[i].reason << '\n';
    }
    if (result.skipped.size() > kShown) {
      console.out() << "  ... and " << result.skipped.size() - kShown
                    << " more (run with --verbose to list all)\n";
      if (console.common().verbose) {
        for (size_t i = kShown; i < result.skipped.size(); ++i) {
          console.out() << "  skipped " << result.skipped[i].where << ": "
                        << result.skipped[i].reason << '\n';
        }
      }
    }
    return kExitSuccess;
  }

 private:
  size_t CountPathsOutside(const std::vector<ManifestRecord>& records) const {
    return std::count_if(records.begin(), records.end(), [this](const ManifestRecord& record) {
      const std::string& path = record.path.empty() ? record.archive : record.path;
      return !path.empty() && !IsInsideManifestFolder(out_, path);
    });
  }

  std::string RequireClass() const {
    if (class_name_.empty()) throw UsageError("--class is required with --from " + format_);
    return class_name_;
  }

  std::string format_;
  std::vector<std::string> inputs_;
  std::string class_name_;
  std::string license_;
  ImageNetImportOptions imagenet_;
  std::string out_;
};

class DatasetFetchCommand : public Command {
 public:
  void Configure(CLI::App& app) override {
    app.add_option("manifests", manifests_, "Manifest files (JSON Lines) to build from")
        ->required()
        ->check(CLI::ExistingFile);
    app.add_option("--out", options_.out_dir, "Dataset folder to build or update")
        ->required()
        ->check(OutputFolderPath())
        ->type_name("DIR");
    app.add_option("--cache", options_.cache_dir,
                   "Download cache (default: OUT/../.cache, shared by the datasets beside OUT)")
        ->type_name("DIR");
    app.add_option("--rejects",
                   options_.rejects_file,
                   "Rejects file: one id per line (and a reason) of images rejected on review")
        ->check(RegularInputFile())
        ->type_name("FILE");
    FetchOptions& fetch = options_.fetch;
    app.add_flag("--offline", fetch.offline, "Build from the download cache only");
    app.add_flag("--allow-file-urls", fetch.allow_file_urls, "Also fetch file:// URLs");
    app.add_flag("--allow-outside-paths", options_.allow_outside_paths,
                 "Also read local files (path, archive) outside the manifest's folder");
    app.add_flag("--force", options_.force,
                 "Build in a non-empty folder that is no woc dataset, beside its files (woc "
                 "deletes no file it did not write)");
    // What needs two options (--max-backoff at least --backoff, the fractions together, a pixel
    // limit above the minimum size) DatasetBuildOptions::Check() refuses before any work.
    app.add_option("--transfers", fetch.max_transfers, "Downloads at once")
        ->check(Between(1, 256, "a transfer count"))
        ->capture_default_str();
    app.add_option("--per-host", fetch.max_per_host, "Downloads at once from one host")
        ->check(Between(1, 64, "a transfer count"))
        ->capture_default_str();
    AddDownloadOptions(app, fetch);
    app.add_option("--timeout",
                   fetch.transfer_timeout_seconds,
                   "Abort a download that takes longer than this many seconds")
        ->check(Above(0, "a time in seconds"))
        ->capture_default_str();
    app.add_option("--backoff", fetch.backoff_seconds, "Seconds before the first retry (doubles)")
        ->check(AtLeast(0, "a time in seconds"))
        ->capture_default_str();
    app.add_option("--max-backoff", fetch.max_backoff_seconds,
                   "Longest wait between retries (s; at least --backoff)")
        ->check(AtLeast(0, "a time in seconds"))
        ->capture_default_str();
    app.add_option("--max-retry-after", fetch.max_retry_after_seconds,
                   "A server's Retry-After beyond this many seconds fails the URL")
        ->check(AtLeast(0, "a time in seconds"))
        ->capture_default_str();
    app.add_option("--max-bytes", fetch.max_bytes, "Size cap of a download or local file")
        ->check(AtLeast(1, "a size in bytes"))
        ->capture_default_str();
    app.add_option("--max-redirects", fetch.max_redirects, "Longest redirect chain followed")
        ->check(AtLeast(0, "a redirect count"))
        ->capture_default_str();
    app.add_option("--min-width", options_.limits.min_width_px,
                   "Images and crops narrower than this are refused (pixels)")
        ->check(AtLeast(1, "a width in pixels"))
        ->capture_default_str();
    app.add_option("--min-height", options_.limits.min_height_px,
                   "Images and crops lower than this are refused (pixels)")
        ->check(AtLeast(1, "a height in pixels"))
        ->capture_default_str();
    app.add_option("--max-pixels", options_.limits.max_pixels,
                   "Images with more pixels are refused before decoding (at least "
                   "--min-width x --min-height)")
        ->check(AtLeast(1, "a pixel count"))
        ->capture_default_str();
    app.add_option("--margin", options_.crop_margin,
                   "Added around each crop box, as a fraction of its width and height")
        ->check(Between(0, 1, "a crop margin % (a fraction of the box)"))
        ->capture_default_str();
    app.add_option("--resize", options_.resize_max_side_px,
                   "Shrink images whose longer side exceeds this (pixels; 0 = keep)")
        ->check(AtLeast(0, "a side % pixels (0 = keep)"))
        ->capture_default_str();
    app.add_option("--near-duplicate-distance", options_.near_duplicate_distance,
                   "Largest pHash Hamming distance of near duplicates (-1 = off)")
        ->check(Between(-1, 64, "a Hamming distance % (-1 = off)"))
        ->capture_default_str();
    app.add_option("--train", options_.split.train_count, "Train images per class")
        ->check(AtLeast(0, "an image count"))
        ->capture_default_str();
    app.add_option("--test", options_.split.test_count, "Test images per class")
        ->check(AtLeast(0, "an image count"))
        ->capture_default_str();
    app.add_option("--train-fraction", options_.split.train_fraction,
                   "Fraction of each class for train (with --test-fraction, instead of counts)")
        ->check(Between(0, 1, "a fraction"))
        ->capture_default_str();
    app.add_option("--test-fraction", options_.split.test_fraction,
                   "Fraction of each class for test (with --train-fraction; the two at most 1)")
        ->check(Between(0, 1, "a fraction"))
        ->capture_default_str();
    app.add_option("--seed", options_.split.seed, "Seed of the split order")->capture_default_str();
  }

  int Run(Console& console) override {
    options_.workers = console.common().threads;
    options_.Check();
    auto progress = console.MakeProgress();
    const DatasetBuildSummary summary =
        BuildDataset({manifests_.begin(), manifests_.end()}, options_, progress.get(),
                     &InterruptToken());
    console.out() << summary.BriefReport() << "full summary: "
                  << (options_.out_dir / kDatasetSummaryName).string() << '\n';
    return ExitStatusOf(summary);
  }

 private:
  std::vector<std::string> manifests_;
  DatasetBuildOptions options_;
};

class DatasetReviewCommand : public Command {
 public:
  void Configure(CLI::App& app) override {
    app.add_option("dataset", dataset_, "Dataset folder (with index.jsonl)")
        ->required()
        ->check(CLI::ExistingDirectory);
    app.add_option("--out", options_.out_dir, "Folder of the pages (default: DATASET/review)")
        ->check(OutputFolderPath())
        ->type_name("DIR");
    AddForceOption(app, options_.force);
    app.add_option("--cache", options_.cache_dir,
                   "Download cache with the source images (default: the build's)")
        ->type_name("DIR");
    app.add_option("--rejects", options_.rejects_file,
                   "Rejects file the pages name (default: the build's, else rejects.txt)")
        ->type_name("FILE");
    app.add_option("--thumbnail", options_.thumbnail_px, "Longer side of the thumbnails (pixels)")
        ->check(Between(16, 2048, "a thumbnail size in pixels"))
        ->capture_default_str();
  }

  int Run(Console& console) override {
    options_.Check();
    auto progress = console.MakeProgress();
    const ReviewSummary summary =
        WriteDatasetReview(dataset_, options_, progress.get(), &InterruptToken());
    console.out() << summary.BriefReport();
    return kExitSuccess;
  }

 private:
  std::string dataset_;
  ReviewOptions options_;
};

}  // namespace

std::unique_ptr<Command> MakeDatasetCheckCommand() {
  return std::make_unique<DatasetCheckCommand>();
}
std::unique_ptr<Command> MakeDatasetImportCommand() {
  return std::make_unique<DatasetImportCommand>();
}
std::unique_ptr<Command> MakeDatasetFetchCommand() {
  return std::make_unique<DatasetFetchCommand>();
}
std::unique_ptr<Command> MakeDatasetReviewCommand() {
  return std::make_unique<DatasetReviewCommand>();
}

}  // namespace woc::cli
