# woc::toolkit: the offline parts (datasets, feature caches, training, evaluation, reports).
# Static: it is linked into the woc command and the tests, never shipped to a vehicle.

add_library(woc_toolkit STATIC
  src/atomic_file.cc
  src/bundle_export.cc
  src/csv_reader.cc
  src/demo.cc
  src/dataset_build.cc
  src/dataset_dedupe.cc
  src/dataset_folder.cc
  src/dataset_images.cc
  src/dataset_sources.cc
  src/dataset_split.cc
  src/dataset_summary.cc
  src/dataset_review.cc
  src/failure_reason.cc
  src/fetch.cc
  src/http_download.cc
  src/image_check.cc
  src/hamming_index.cc
  src/perceptual_hash.cc
  src/tar_reader.cc
  src/evaluation.cc
  src/feature_set.cc
  src/importers.cc
  src/manifest.cc
  src/model_check.cc
  src/model_fetch.cc
  src/feature_cache.cc
  src/feature_extraction.cc
  src/int8_dataset_calibration.cc
  src/feature_journal.cc
  src/image_dataset.cc
  src/progress.cc
  src/report.cc
  src/recipe_set.cc
  src/reproduction.cc
  src/svm_training.cc
  src/detection_run.cc
  src/recording.cc
  src/synthetic_warehouse.cc
  src/teach_in.cc
  src/tracking_metrics.cc
  src/system_info.cc
)
add_library(woc::toolkit ALIAS woc_toolkit)
target_include_directories(woc_toolkit PUBLIC "${CMAKE_CURRENT_SOURCE_DIR}/include")
target_link_libraries(woc_toolkit
  PUBLIC woc::runtime woc::synthetic opencv_ml
  PRIVATE hdf5::hdf5_cpp hdf5::hdf5 LIBSVM::LIBSVM CURL::libcurl pugixml::pugixml)
woc_set_warnings(woc_toolkit)
