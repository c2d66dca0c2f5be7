// Contact sheets for reviewing a built dataset by eye (`woc dataset review`): one HTML page per
// class with a thumbnail of each image linking to the full image, a reject box, and its id,
// split, source and crop box under a disclosure. Where the source image is still at hand (the
// download cache, the local file or tar member, verified by its SHA-256) a small copy of it is
// written once per photo, and hovering over a crop (or its "in source" button, or the key s)
// shows the crop's box drawn on it. Each page says how to reject an image: the exact line to
// add to the rejects file, which the next `woc dataset fetch --rejects FILE` applies. Ticking
// images collects their lines in a text box; the ticks are kept in the browser's localStorage
// (per dataset and class), so a reload keeps them. Keys: j / right arrow next, k / left arrow
// previous, x reject, s source. The pages are self-contained (html_page.h): no network.
//
//   OUT/index.html              the classes with their counts per split
//   OUT/CLASS.html              the contact sheet of a class
//   OUT/thumbs/CLASS/ID.jpg     the image, shrunk to thumbnail_px
//   OUT/thumbs/sources/SHA.jpg  a source photo, shrunk to source_px
#pragma once

#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "woc/toolkit/support/progress.h"

namespace woc {

struct ReviewOptions {
  std::filesystem::path out_dir;    // Where the pages go; "" = DATASET/review.
  std::filesystem::path cache_dir;  // Download cache; "" = the one in DATASET/summary.json.
  std::string rejects_file;         // Named on the pages; "" = the build's, else "rejects.txt".
  int thumbnail_px = 256;           // Longer side of a thumbnail (the image itself), pixels.
  int source_px = 480;              // Longer side of a source photo's copy, pixels.
  bool force = false;               // Write beside files woc did not write in out_dir (kept).

  // Throws UsageError for a thumbnail size outside 16..2048 or a source size outside 16..4096.
  void Check() const;
};

struct ReviewSummary {
  std::filesystem::path out_dir;
  std::filesystem::path index_page;
  std::vector<std::filesystem::path> class_pages;
  size_t images = 0;
  size_t crops_on_source = 0;       // Crops drawn on their source image.
  size_t crops_without_source = 0;  // Crops whose source is gone (the crop alone is shown).
  double seconds = 0;

  std::string BriefReport() const;
  nlohmann::json ToJson() const;
};

// Writes the contact sheets of the dataset at `dataset` (its index.jsonl). Throws IoError when
// the index cannot be read or the pages cannot be written, InputError naming the index and line
// for a malformed record, CancelledError when `cancel` fires, UsageError before writing when
// out_dir is the dataset folder or a folder woc may not write (output_folder.h: "dataset review"
// is its command; a rerun replaces only its own pages and thumbnails). `progress` gets a
// "thumbnails" task.
ReviewSummary WriteDatasetReview(const std::filesystem::path& dataset,
                                 const ReviewOptions& options,
                                 ProgressReporter* progress = nullptr,
                                 const CancellationToken* cancel = nullptr);

}  // namespace woc
