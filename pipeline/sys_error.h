#pragma once
// The system's reason for the last failed call (errno), for error messages: "No space left on device".
#include <cerrno>
#include <cstring>
#include <string>

namespace psm {

//! strerror(errno), or "unknown system error" when errno is 0 (e.g. a stream failed without a system call failing).
inline std::string system_reason() { return errno != 0 ? std::strerror(errno) : "unknown system error"; }

}  // namespace psm
