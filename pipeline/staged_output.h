#pragma once
// All-or-nothing output folders. A run writes into a staging folder beside the final one; commit() swaps it into
// place atomically (Linux renameat2 RENAME_EXCHANGE), so a failed or killed run never leaves half-written assets and
// never clobbers the previous good ones. Staging folders of dead runs are removed on the next run.
#include <filesystem>

namespace psm {

class StagedOutput {
 public:
  //! Creates the parent folders if needed, refuses a `final_dir` that is a file or a non-empty folder psmesh did not
  //! write (no report.json), removes stale staging folders of dead processes and creates a fresh staging folder.
  //! \throw OutputError naming the folder and the system's reason.
  explicit StagedOutput(std::filesystem::path final_dir);
  ~StagedOutput();  //!< removes the staging folder unless committed
  StagedOutput(const StagedOutput&) = delete;
  StagedOutput& operator=(const StagedOutput&) = delete;

  const std::filesystem::path& staging_dir() const { return staging_; }
  const std::filesystem::path& final_dir() const { return final_; }
  //! Moves the staging folder into place, replacing any previous output. \throw OutputError
  void commit();

 private:
  std::filesystem::path final_, staging_;
  bool committed_ = false;
};

}  // namespace psm
