#include "features/hdf5_write_guard.h"

#include <algorithm>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <fcntl.h>
#include <mutex>
#include <new>
#include <sys/stat.h>
#include <unistd.h>

#include "woc/runtime/base/error.h"

namespace woc::internal {
namespace {

// What the file access properties carry to the driver's open callback.
struct DriverInfo {
  Hdf5WriteGuard* guard;
};

// HDF5 fills `base`; it must come first.
struct GuardedFile {
  H5FD_t base;
  int fd = -1;
  dev_t device = 0;
  ino_t inode = 0;
  haddr_t eoa = 0;
  haddr_t eof = 0;
  Hdf5WriteGuard* guard = nullptr;
};

constexpr haddr_t kMaxAddress = (static_cast<haddr_t>(1) << (8 * sizeof(off_t) - 1)) - 1;

GuardedFile* Cast(H5FD_t* file) { return reinterpret_cast<GuardedFile*>(file); }
const GuardedFile* Cast(const H5FD_t* file) { return reinterpret_cast<const GuardedFile*>(file); }

H5FD_t* Open(const char* name, unsigned flags, hid_t access, haddr_t max_address) {
  const auto* info = static_cast<const DriverInfo*>(H5Pget_driver_info(access));
  if (info == nullptr || info->guard == nullptr || max_address == 0) return nullptr;
  int open_flags = (flags & H5F_ACC_RDWR) ? O_RDWR : O_RDONLY;
  if (flags & H5F_ACC_TRUNC) open_flags |= O_TRUNC;
  if (flags & H5F_ACC_CREAT) open_flags |= O_CREAT;
  if (flags & H5F_ACC_EXCL) open_flags |= O_EXCL;
  const int fd = ::open(name, open_flags | O_CLOEXEC, 0666);
  // HDF5 first tries without creating, to find out whether the file exists: not an error yet.
  if (fd < 0) {
    if (flags & H5F_ACC_CREAT) info->guard->RecordError(errno);
    return nullptr;
  }
  struct stat status {};
  if (::fstat(fd, &status) != 0) {
    info->guard->RecordError(errno);
    ::close(fd);
    return nullptr;
  }
  auto* file = new (std::nothrow) GuardedFile();
  if (file == nullptr) {
    ::close(fd);
    return nullptr;
  }
  file->fd = fd;
  file->device = status.st_dev;
  file->inode = status.st_ino;
  file->eof = static_cast<haddr_t>(status.st_size);
  file->guard = info->guard;
  return &file->base;
}

herr_t Close(H5FD_t* handle) {
  GuardedFile* file = Cast(handle);
  if (::close(file->fd) != 0) file->guard->RecordError(errno);
  delete file;
  return 0;
}

int Compare(const H5FD_t* a, const H5FD_t* b) {
  const GuardedFile* x = Cast(a);
  const GuardedFile* y = Cast(b);
  if (x->device != y->device) return x->device < y->device ? -1 : 1;
  if (x->inode != y->inode) return x->inode < y->inode ? -1 : 1;
  return 0;
}

herr_t Query(const H5FD_t*, unsigned long* flags) {
  // As sec2: let HDF5 gather small metadata and raw data into larger writes.
  if (flags != nullptr) {
    *flags = H5FD_FEAT_AGGREGATE_METADATA | H5FD_FEAT_ACCUMULATE_METADATA | H5FD_FEAT_DATA_SIEVE |
             H5FD_FEAT_AGGREGATE_SMALLDATA | H5FD_FEAT_POSIX_COMPAT_HANDLE |
             H5FD_FEAT_DEFAULT_VFD_COMPATIBLE;
  }
  return 0;
}

haddr_t GetEoa(const H5FD_t* file, H5FD_mem_t) { return Cast(file)->eoa; }

herr_t SetEoa(H5FD_t* file, H5FD_mem_t, haddr_t address) {
  Cast(file)->eoa = address;
  return 0;
}

haddr_t GetEof(const H5FD_t* file, H5FD_mem_t) { return Cast(file)->eof; }

herr_t GetHandle(H5FD_t* file, hid_t, void** handle) {
  *handle = &Cast(file)->fd;
  return 0;
}

herr_t Read(H5FD_t* handle, H5FD_mem_t, hid_t, haddr_t address, size_t size, void* buffer) {
  GuardedFile* file = Cast(handle);
  auto* bytes = static_cast<char*>(buffer);
  size_t done = 0;
  while (done < size) {
    const ssize_t n =
        ::pread(file->fd, bytes + done, size - done, static_cast<off_t>(address + done));
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) break;  // Past the end of the file (or unreadable): zeros, as sec2 gives.
    done += static_cast<size_t>(n);
  }
  std::memset(bytes + done, 0, size - done);
  file->guard->OverlayKept(address, buffer, size);
  return 0;
}

herr_t Write(H5FD_t* handle, H5FD_mem_t, hid_t, haddr_t address, size_t size, const void* buffer) {
  GuardedFile* file = Cast(handle);
  const auto* bytes = static_cast<const char*>(buffer);
  size_t done = 0;
  while (!file->guard->failed() && done < size) {
    const ssize_t n =
        ::pwrite(file->fd, bytes + done, size - done, static_cast<off_t>(address + done));
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      file->guard->RecordError(n < 0 ? errno : ENOSPC);
      break;
    }
    done += static_cast<size_t>(n);
  }
  if (file->guard->failed()) file->guard->KeepInMemory(address, buffer, size);
  file->eof = std::max(file->eof, address + size);
  return 0;
}

herr_t Truncate(H5FD_t* handle, hid_t, hbool_t) {
  GuardedFile* file = Cast(handle);
  if (file->eoa == file->eof) return 0;
  if (!file->guard->failed() && ::ftruncate(file->fd, static_cast<off_t>(file->eoa)) != 0) {
    file->guard->RecordError(errno);
  }
  file->eof = file->eoa;
  return 0;
}

H5FD_class_t MakeDriverClass() {
  H5FD_class_t driver{};
  driver.name = "woc_write_guard";
  driver.maxaddr = kMaxAddress;
  driver.fc_degree = H5F_CLOSE_WEAK;
  driver.fapl_size = sizeof(DriverInfo);
  driver.open = Open;
  driver.close = Close;
  driver.cmp = Compare;
  driver.query = Query;
  driver.get_eoa = GetEoa;
  driver.set_eoa = SetEoa;
  driver.get_eof = GetEof;
  driver.get_handle = GetHandle;
  driver.read = Read;
  driver.write = Write;
  driver.truncate = Truncate;
  const H5FD_mem_t map[H5FD_MEM_NTYPES] = H5FD_FLMAP_DICHOTOMY;
  std::copy(std::begin(map), std::end(map), std::begin(driver.fl_map));
  return driver;
}

// Registered once; HDF5 keeps the class until it shuts down at exit.
hid_t DriverId() {
  static const H5FD_class_t driver = MakeDriverClass();
  static const hid_t id = H5FDregister(&driver);
  return id;
}

}  // namespace

Hdf5WriteGuard::Hdf5WriteGuard() {
  const hid_t driver = DriverId();
  if (driver < 0) throw IoError("cannot register woc's HDF5 file driver");
  access_ = H5Pcreate(H5P_FILE_ACCESS);
  const DriverInfo info{this};
  if (access_ < 0 || H5Pset_driver(access_, driver, &info) < 0) {
    if (access_ >= 0) H5Pclose(access_);
    throw IoError("cannot set up HDF5 file access properties");
  }
}

Hdf5WriteGuard::~Hdf5WriteGuard() { H5Pclose(access_); }

std::string Hdf5WriteGuard::error() const {
  return error_number_ == 0 ? std::string() : std::string(std::strerror(error_number_));
}

void Hdf5WriteGuard::RecordError(int error_number) {
  if (error_number_ == 0) error_number_ = error_number == 0 ? EIO : error_number;
}

void Hdf5WriteGuard::KeepInMemory(haddr_t address, const void* data, size_t size) {
  const auto* bytes = static_cast<const char*>(data);
  kept_.emplace_back(address, std::vector<char>(bytes, bytes + size));
}

void Hdf5WriteGuard::OverlayKept(haddr_t address, void* buffer, size_t size) const {
  auto* bytes = static_cast<char*>(buffer);
  for (const auto& [start, data] : kept_) {
    const haddr_t begin = std::max(start, address);
    const haddr_t end = std::min<haddr_t>(start + data.size(), address + size);
    if (begin >= end) continue;
    std::memcpy(bytes + (begin - address), data.data() + (begin - start), end - begin);
  }
}

}  // namespace woc::internal
