// The whole public API of woc::runtime, the library a vehicle links. Each room of
// woc/runtime/ is one stage; including this header is the same as including all of them.
#pragma once

// base/: errors with context, logging, safe input, names, hashing, threads, build facts
#include "woc/runtime/base/build_info.h"
#include "woc/runtime/base/error.h"
#include "woc/runtime/base/file_reading.h"
#include "woc/runtime/base/json_input.h"
#include "woc/runtime/base/log.h"
#include "woc/runtime/base/names.h"
#include "woc/runtime/base/sha256.h"
#include "woc/runtime/base/threading.h"

// geometry/: the camera, the floor plane, boxes projected into the image
#include "woc/runtime/geometry/camera.h"
#include "woc/runtime/geometry/footprint.h"
#include "woc/runtime/geometry/ground_plane.h"
#include "woc/runtime/geometry/roi.h"

// perception/: obstacles from depth, plausible sizes per class, the frame pipeline, tracks
#include "woc/runtime/perception/depth_segmentation.h"
#include "woc/runtime/perception/floor_tracking.h"
#include "woc/runtime/perception/obstacle.h"
#include "woc/runtime/perception/pipeline.h"
#include "woc/runtime/perception/size_filter.h"
#include "woc/runtime/perception/tracker.h"

// features/: model descriptions and the CNN / HOG feature extractors
#include "woc/runtime/features/dnn_feature_extractor.h"
#include "woc/runtime/features/feature_extractor.h"
#include "woc/runtime/features/feature_extractor_factory.h"
#include "woc/runtime/features/feature_pooling.h"
#include "woc/runtime/features/hog_feature_extractor.h"
#include "woc/runtime/features/int8_calibration.h"
#include "woc/runtime/features/model_description.h"
#include "woc/runtime/features/onednn_network.h"

// classification/: linear SVMs, the classifier, model bundles, the bundle-driven step
#include "woc/runtime/classification/bundle_obstacle_classifier.h"
#include "woc/runtime/classification/bundle_pipeline.h"
#include "woc/runtime/classification/classifier.h"
#include "woc/runtime/classification/linear_classifier.h"
#include "woc/runtime/classification/model_bundle.h"

// the runtime as a whole
#include "woc/runtime/system_info.h"
