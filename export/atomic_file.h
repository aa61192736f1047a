#pragma once
// One way to write an output file: bytes into a sibling temporary file (<file>.tmp), renamed onto the file, so a
// reader never sees half a file and a failed write leaves the old one in place.
#include <filesystem>
#include <string>

namespace psm {

//! Writes `bytes` to `file` atomically; the temporary file is removed on failure.
//! \throw psm::OutputError naming the file when it cannot be written or renamed.
void write_file_atomically(const std::string& bytes, const std::filesystem::path& file);

}  // namespace psm
