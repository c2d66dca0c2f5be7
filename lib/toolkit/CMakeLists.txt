# woc::toolkit: the offline parts (datasets, feature caches, training, evaluation, reports).
# Static: it is linked into the woc command and the tests, never shipped to a vehicle.

add_library(woc_toolkit STATIC
  # support/: atomic writes, progress, downloads, archives, CSV, image checks
  src/support/atomic_file.cc
  src/support/csv_reader.cc
  src/support/failure_reason.cc
  src/support/html_page.cc
  src/support/http_download.cc
  src/support/image_check.cc
  src/support/output_folder.cc
  src/support/progress.cc
  src/support/system_info.cc
  src/support/tar_reader.cc
  # dataset/: manifests, importers, fetch, dedupe, split, review, dataset indexes
  src/dataset/dataset_build.cc
  src/dataset/dataset_dedupe.cc
  src/dataset/dataset_folder.cc
  src/dataset/dataset_images.cc
  src/dataset/dataset_review.cc
  src/dataset/dataset_sources.cc
  src/dataset/dataset_split.cc
  src/dataset/dataset_summary.cc
  src/dataset/fetch.cc
  src/dataset/hamming_index.cc
  src/dataset/image_dataset.cc
  src/dataset/importers.cc
  src/dataset/manifest.cc
  src/dataset/perceptual_hash.cc
  # features/: feature extraction, caches, recipes, int8 calibration, model files
  src/features/feature_cache.cc
  src/features/feature_extraction.cc
  src/features/feature_journal.cc
  src/features/feature_set.cc
  src/features/hdf5_write_guard.cc
  src/features/int8_dataset_calibration.cc
  src/features/model_check.cc
  src/features/model_fetch.cc
  src/features/recipe_set.cc
  # training/: SVM training, evaluation, reports, bundle export
  src/training/bundle_export.cc
  src/training/cross_validation_folds.cc
  src/training/evaluation.cc
  src/training/platt_scaling.cc
  src/training/report.cc
  src/training/html_report.cc
  src/training/run_comparison.cc
  src/training/svm_solvers.cc
  src/training/svm_training.cc
  src/training/train_model.cc
  # detection/: recordings, teach-in, detection runs, tracking metrics, synthetic drives
  src/detection/detection_html.cc
  src/detection/detection_run.cc
  src/detection/drive_pictures.cc
  src/detection/recording.cc
  src/detection/synthetic_warehouse.cc
  src/detection/teach_in.cc
  src/detection/tracking_metrics.cc
  # experiments/: the paper's tables and the demo
  src/experiments/demo.cc
  src/experiments/reproduction.cc
)
add_library(woc::toolkit ALIAS woc_toolkit)
target_include_directories(woc_toolkit PUBLIC "${CMAKE_CURRENT_SOURCE_DIR}/include")
# A room's private headers (e.g. "dataset/dataset_build_internal.h") are named from src/.
target_include_directories(woc_toolkit PRIVATE "${CMAKE_CURRENT_SOURCE_DIR}/src")
target_link_libraries(woc_toolkit
  PUBLIC woc::runtime woc::synthetic opencv_ml opencv_videoio
  PRIVATE hdf5::hdf5_cpp hdf5::hdf5 LIBSVM::LIBSVM CURL::libcurl pugixml::pugixml)
woc_set_warnings(woc_toolkit)
