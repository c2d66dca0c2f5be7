// Importers turn the public sources' own formats into manifest records:
//  * ImageNet: URL lists ("WNID_N<TAB>URL", as in fall11_urls.txt) with the bounding-box XML
//    files (PASCAL VOC style), or a local synset folder or tar;
//  * the INRIA person dataset: its folder layout and PASCAL v1.00 annotation text files;
//  * saved Bing Image Search API v7 JSON responses (the API was retired in August 2025);
//  * plain URL lists and plain folders.
// Each importer keeps going past bad entries and reports each one it skipped, with the reason.
// Messages quote input text as a short, escaped JSON string (DescribeJson), never raw bytes.
#pragma once

#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "woc/toolkit/dataset/manifest.h"

namespace woc {

struct ImportSkip {
  std::string where;   // "file:line" or "file" or "archive:member".
  std::string reason;  // Why it was skipped.
};

struct ImportResult {
  std::vector<ManifestRecord> records;
  std::vector<ImportSkip> skipped;

  void Append(ImportResult other);
};

// ---- Parsers (each throws InputError naming `source` and the line or element) ----

// One object of a PASCAL VOC annotation.
struct VocObject {
  std::string name;  // For ImageNet, the WNID.
  PixelBox box;      // Converted from VOC's 1-based inclusive corners.
};

struct VocAnnotation {
  std::string filename;  // <filename>, without extension for ImageNet.
  int width = 0;
  int height = 0;
  std::vector<VocObject> objects;
};

// Parses a PASCAL VOC / ImageNet bounding-box XML document. Boxes are clipped to the image size
// when it is given; a box that is empty after clipping is an error.
VocAnnotation ParseVocAnnotation(std::string_view xml, const std::string& source);

// One annotated person of an INRIA annotation file.
struct InriaAnnotation {
  std::string image_filename;  // Relative to the dataset root, e.g. "Train/pos/crop_000010.png".
  int width = 0;
  int height = 0;
  std::vector<PixelBox> boxes;  // Converted from INRIA's inclusive corners.
};

// Parses an INRIA person annotation ("# PASCAL Annotation Version 1.00" text).
InriaAnnotation ParseInriaAnnotation(std::string_view text, const std::string& source);

// One image result of a saved Bing Image Search v7 response.
struct BingImage {
  std::string content_url;
  std::string host_page_url;
  std::string encoding_format;
  int width = 0;
  int height = 0;
  std::string image_id;
  std::string name;
};

// Parses a saved response: an object with "value": [ ... ]. Entries without a usable
// contentUrl are returned in `skipped`.
std::vector<BingImage> ParseBingResponse(std::string_view json, const std::string& source,
                                         std::vector<ImportSkip>* skipped);

// ---- Importers ----

struct ImageNetImportOptions {
  std::string class_name = "forklift";  // Class the records get.
  std::vector<std::string> wnids;       // Synsets to keep, e.g. {"n03384352"}; empty = all.
  std::filesystem::path boxes_dir;      // Folder of VOC XML files (WNID/WNID_N.xml or WNID_N.xml).
  bool boxes_only = false;              // Keep only images that have a bounding box.
  std::string license = "ImageNet terms of access: non-commercial research and education";
};

// Reads an ImageNet URL list.
ImportResult ImportImageNetUrls(const std::filesystem::path& url_list,
                                const ImageNetImportOptions& options);

// Reads a local ImageNet synset folder (WNID_N.JPEG files) or synset tar (same names inside).
// A tar is read by TarIndex's rules (woc/toolkit/support/tar_reader.h): its regular-file members in
// archive order, each name once; it throws InputError for a tar that TarIndex refuses.
ImportResult ImportImageNetLocal(const std::filesystem::path& folder_or_tar,
                                 const ImageNetImportOptions& options);

struct InriaImportOptions {
  std::string class_name = "human";
  std::vector<std::string> splits = {"Train", "Test"};  // Subfolders of the dataset root.
  std::string license = "INRIA person dataset: research use";
};

// Reads the INRIA person dataset's layout: ROOT/<Split>/annotations/*.txt naming images under
// ROOT. Records point at the images with `path`, one record per image with all its boxes.
ImportResult ImportInria(const std::filesystem::path& root, const InriaImportOptions& options);

struct BingImportOptions {
  std::string class_name;
  std::string license = "unknown: a Bing search result; check the host page";
};

// Reads saved Bing Image Search v7 responses.
ImportResult ImportBingResponses(const std::vector<std::filesystem::path>& responses,
                                 const BingImportOptions& options);

struct PlainImportOptions {
  std::string class_name;
  ImageSource source = ImageSource::kLocal;
  std::string license;
};

// A text file with one http(s) URL per line ('#' comments allowed).
ImportResult ImportUrlList(const std::filesystem::path& url_list,
                           const PlainImportOptions& options);

// Every image file (by extension) in a folder, recursively, in sorted order.
ImportResult ImportFolder(const std::filesystem::path& folder, const PlainImportOptions& options);

// Throws UsageError when the manifest to write, `out`, is one of the `inputs` or a file that
// one of the imported `records` points at (also by another name: a link, "..", a relative path),
// so that an import never overwrites what it reads. Works whether or not `out` exists yet.
void CheckImportOutput(const std::vector<std::filesystem::path>& inputs,
                       const std::vector<ManifestRecord>& records,
                       const std::filesystem::path& out);

// Turns arbitrary text into a valid record id part: keeps [A-Za-z0-9._-], replaces the rest by
// '_', and shortens long text with a hash so ids stay unique.
std::string SanitizeIdPart(std::string_view text);

}  // namespace woc
