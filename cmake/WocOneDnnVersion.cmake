# woc_check_onednn_version(<include dir>): stops the configure step unless the oneDNN headers
# found are of major version 2. The engine (lib/runtime/src/features/onednn_network.cc) is
# written against the 2.x API (operation descriptors such as convolution_forward::desc,
# primitive_attr::set_output_scales), which oneDNN 3.0 removed; without this check a newer
# oneDNN fails at compile time with errors that do not say so. Sets WOC_DNNL_VERSION.
function(woc_check_onednn_version include_dir)
  set(header "${include_dir}/oneapi/dnnl/dnnl_version.h")
  if(NOT EXISTS "${header}")
    message(FATAL_ERROR "oneDNN: ${header} not found, so its version is unknown; woc needs "
                        "oneDNN 2.x (>= 2.0, < 3.0; Debian bookworm's libdnnl-dev is 2.6)")
  endif()
  file(STRINGS "${header}" lines REGEX "^#define DNNL_VERSION_(MAJOR|MINOR|PATCH) +[0-9]+")
  foreach(part MAJOR MINOR PATCH)
    set(${part} "")
    foreach(line IN LISTS lines)
      if(line MATCHES "^#define DNNL_VERSION_${part} +([0-9]+)")
        set(${part} "${CMAKE_MATCH_1}")
      endif()
    endforeach()
    if(${part} STREQUAL "")
      message(FATAL_ERROR "oneDNN: ${header} has no DNNL_VERSION_${part}; woc needs oneDNN 2.x")
    endif()
  endforeach()
  set(version "${MAJOR}.${MINOR}.${PATCH}")
  if(NOT MAJOR EQUAL 2)
    message(FATAL_ERROR "oneDNN ${version} found (${header}), but woc needs oneDNN 2.x "
                        "(>= 2.0, < 3.0): its engine uses the 2.x API that oneDNN 3.0 removed. "
                        "Install oneDNN 2 (Debian bookworm: libdnnl-dev 2.6) or point "
                        "WOC_DNNL_INCLUDE_DIR and WOC_DNNL_LIBRARY at one.")
  endif()
  set(WOC_DNNL_VERSION "${version}" PARENT_SCOPE)
endfunction()
