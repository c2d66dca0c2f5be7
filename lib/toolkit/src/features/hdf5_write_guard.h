// A file driver for the HDF5 files woc writes, so that a full disk ends in an error, not a crash.
//
// HDF5 1.10 cannot take back a failed write: once a write inside H5Dwrite or H5Fclose fails, the
// file cannot be closed (H5Fclose fails and leaves it half torn down), and the library crashes
// when it tidies up at exit. This driver writes like HDF5's own POSIX driver (sec2), but never
// reports a failed write or truncation to HDF5: it remembers the first error and from then on
// keeps what HDF5 writes in memory, so HDF5 reads back what it wrote and closes cleanly. The
// writer asks failed() after each step, stops writing (so the memory held stays small) and
// reports the error itself. The files have no driver-specific superblock data: any HDF5 reader
// reads them as plain files.
#pragma once

#include <filesystem>
#include <hdf5.h>
#include <string>
#include <utility>
#include <vector>

namespace woc::internal {

class Hdf5WriteGuard {
 public:
  Hdf5WriteGuard();
  ~Hdf5WriteGuard();
  Hdf5WriteGuard(const Hdf5WriteGuard&) = delete;
  Hdf5WriteGuard& operator=(const Hdf5WriteGuard&) = delete;

  // File access properties that make H5Fcreate/H5Fopen use this guard. Valid while the guard
  // lives; the guard must outlive every file opened with them.
  hid_t access_properties() const { return access_; }

  // True once a write, truncation or open failed.
  bool failed() const { return error_number_ != 0; }
  // What failed, e.g. "No space left on device"; "" when nothing did.
  std::string error() const;

  // Used by the driver's callbacks only.
  void RecordError(int error_number);
  void KeepInMemory(haddr_t address, const void* data, size_t size);
  // Lays what was kept in memory over `buffer`, which holds bytes [address, address + size).
  void OverlayKept(haddr_t address, void* buffer, size_t size) const;

 private:
  hid_t access_ = -1;
  int error_number_ = 0;
  std::vector<std::pair<haddr_t, std::vector<char>>> kept_;  // In the order written.
};

}  // namespace woc::internal
