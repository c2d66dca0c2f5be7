// Images: each record's bytes decoded, cut into crops, shrunk, written as PNG and hashed.
#include <algorithm>
#include <cctype>
#include <cmath>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "dataset/dataset_build_internal.h"

#include "woc/runtime/base/error.h"
#include "woc/runtime/base/names.h"
#include "woc/runtime/base/sha256.h"
#include "woc/toolkit/dataset/perceptual_hash.h"
#include "woc/toolkit/support/atomic_file.h"

namespace woc::internal::dataset {
namespace {

namespace fs = std::filesystem;

std::string BoxText(const cv::Rect& rect) {
  return "[" + std::to_string(rect.x) + ", " + std::to_string(rect.y) + ", " +
         std::to_string(rect.x + rect.width) + ", " + std::to_string(rect.y + rect.height) + "]";
}

// The box widened by the margin on each side, clipped to the image; empty when the box lies
// outside the image.
cv::Rect CropRect(const PixelBox& box, double margin, const cv::Size& size) {
  const int dx = static_cast<int>(std::lround(margin * box.width()));
  const int dy = static_cast<int>(std::lround(margin * box.height()));
  const cv::Rect inside(0, 0, size.width, size.height);
  const cv::Rect original(box.x_min, box.y_min, box.width(), box.height());
  if ((original & inside).empty()) return {};
  const cv::Rect widened(
      box.x_min - dx, box.y_min - dy, box.width() + 2 * dx, box.height() + 2 * dy);
  return widened & inside;
}

// Writes the PNG unless the file already holds exactly these bytes; returns whether it wrote.
bool WriteImageFile(const fs::path& path, const std::vector<uchar>& png, const std::string& sha) {
  std::error_code error;
  if (fs::is_regular_file(path, error) &&
      static_cast<size_t>(fs::file_size(path, error)) == png.size() && Sha256OfFile(path) == sha) {
    return false;
  }
  WriteFileAtomically(path,
                      std::string_view(reinterpret_cast<const char*>(png.data()), png.size()));
  return true;
}

}  // namespace

std::string CropId(const std::string& record_id, size_t box) {
  return record_id + kCropSeparator + std::to_string(box);
}

bool IsValidImageId(std::string_view id) {
  const auto separator = id.find(kCropSeparator);
  if (separator == std::string_view::npos) return IsSafeName(id);
  const std::string_view digits = id.substr(separator + 1);
  return IsSafeName(id.substr(0, separator)) && !digits.empty() && digits.size() <= 6 &&
         std::all_of(digits.begin(), digits.end(), [](char c) { return c >= '0' && c <= '9'; });
}

RecordResult ImageMaker::Make(size_t index) {
  const Record& record = records_[index];
  const ManifestRecord& m = record.manifest_record;
  RecordResult result;
  result.attempted = true;
  SourceBytes source = sources_.Read(index);
  result.http_status = source.http_status;
  if (source.failure) {
    result.failure = source.failure;
    return result;
  }
  result.source_sha256 = Sha256Hex(source.bytes);
  if (!m.sha256.empty() && m.url.empty()) {
    std::string expected = m.sha256;
    for (char& c : expected) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    if (expected != result.source_sha256) {
      result.failure = Failure{FailureReason::kSha256Mismatch,
                               "the file is " + ExpectedFound(expected, result.source_sha256)};
      return result;
    }
  }
  DecodedImage decoded = DecodeImageChecked(source.bytes, options_.limits, m.boxes.empty());
  source.bytes.clear();
  source.bytes.shrink_to_fit();
  if (!decoded.ok()) {
    result.failure = decoded.failure;
    return result;
  }
  if (m.boxes.empty()) {
    result.failure = Emit(index, m.id, -1, cv::Rect(), decoded.image, result);
    return result;
  }
  for (size_t b = 0; b < m.boxes.size(); ++b) {
    if (record.rejected_boxes.count(b) != 0) continue;
    const std::string id = CropId(m.id, b);
    const cv::Rect rect = CropRect(m.boxes[b], options_.crop_margin, decoded.image.size());
    const PixelBox& box = m.boxes[b];
    const cv::Rect box_rect(box.x_min, box.y_min, box.width(), box.height());
    if (rect.empty()) {
      result.crop_failures.emplace_back(id,
                                        Failure{FailureReason::kBadCrop,
                                                "box " + BoxText(box_rect) + " lies outside the " +
                                                    std::to_string(decoded.image.cols) + "x" +
                                                    std::to_string(decoded.image.rows) + " image"});
      continue;
    }
    if (rect.width < options_.limits.min_width_px || rect.height < options_.limits.min_height_px) {
      result.crop_failures.emplace_back(
          id,
          Failure{FailureReason::kTooSmall,
                  "crop " + BoxText(rect) + " is " + std::to_string(rect.width) + "x" +
                      std::to_string(rect.height) + ", below the minimum " +
                      std::to_string(options_.limits.min_width_px) + "x" +
                      std::to_string(options_.limits.min_height_px)});
      continue;
    }
    if (auto failure = Emit(index, id, static_cast<int>(b), rect, decoded.image(rect), result)) {
      result.crop_failures.emplace_back(id, std::move(*failure));
    }
  }
  if (result.images.empty() && !result.crop_failures.empty()) {
    // No box gave an image: the record itself failed, for the first box's reason.
    result.failure = result.crop_failures.front().second;
    result.failure->detail = result.crop_failures.front().first + ": " + result.failure->detail;
    result.crop_failures.clear();
  }
  return result;
}

// Writes one image and adds it to `result`; returns the failure when a file woc did not write
// is in its place.
std::optional<Failure> ImageMaker::Emit(size_t index,
                                        const std::string& id,
                                        int box,
                                        const cv::Rect& crop,
                                        const cv::Mat& pixels,
                                        RecordResult& result) {
  const ManifestRecord& m = records_[index].manifest_record;
  cv::Mat image = pixels;
  const int longer = std::max(image.cols, image.rows);
  if (options_.resize_max_side_px > 0 && longer > options_.resize_max_side_px) {
    const double scale = static_cast<double>(options_.resize_max_side_px) / longer;
    cv::Mat resized;
    cv::resize(image,
               resized,
               cv::Size(std::max(1, static_cast<int>(std::lround(image.cols * scale))),
                        std::max(1, static_cast<int>(std::lround(image.rows * scale)))),
               0,
               0,
               cv::INTER_AREA);
    image = resized;
  }
  std::vector<uchar> png;
  if (!cv::imencode(".png", image, png, {cv::IMWRITE_PNG_COMPRESSION, 3})) {
    throw IoError("OpenCV cannot encode PNG", {"", 0, "image '" + id + "'"});
  }
  ImageOut out;
  out.id = id;
  out.record = index;
  out.box = box;
  out.crop = crop;
  out.width = image.cols;
  out.height = image.rows;
  out.sha256 = Sha256Hex(std::string_view(reinterpret_cast<const char*>(png.data()), png.size()));
  out.phash = PerceptualHash(image);
  // Both parts were validated (record ids and class names by the manifest parser); the check
  // keeps it so if that ever changes.
  WOC_CHECK(IsSafeName(m.class_name) && IsValidImageId(id), "unsafe output name " + id);
  out.relative_path = std::string(kImagesFolder) + "/" + m.class_name + "/" + id + ".png";
  const fs::path target = options_.out_dir / out.relative_path;
  if (IsForeignFile(target, out.relative_path, out.sha256)) {
    return Failure{FailureReason::kIoError,
                   target.string() + " is a file woc did not write (no earlier " +
                       std::string(kIndexName) + " lists it); it was left alone"};
  }
  if (WriteImageFile(target, png, out.sha256)) {
    std::lock_guard<std::mutex> lock(written_mutex_);
    written_.insert(out.relative_path);
  }
  result.images.push_back(std::move(out));
  return std::nullopt;
}

// A file other than this image that no earlier index listed is not woc's to overwrite.
bool ImageMaker::IsForeignFile(const fs::path& target,
                               const std::string& relative,
                               const std::string& sha) const {
  std::error_code error;
  if (!fs::exists(fs::symlink_status(target, error)) || earlier_.listed.count(relative) != 0) {
    return false;
  }
  return !fs::is_regular_file(fs::symlink_status(target, error)) || Sha256OfFile(target) != sha;
}

}  // namespace woc::internal::dataset
