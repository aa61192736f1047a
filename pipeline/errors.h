#pragma once
// Typed errors. Every psmesh error derives from psm::Error (a std::runtime_error) and carries the process exit code
// the CLI returns for it. README.md lists ExitCode below as a table; tests/unit/test_exit_codes.cpp keeps them in step.
#include <stdexcept>
#include <string>

namespace psm {

enum class ExitCode : int {
  Ok = 0,
  Internal = 1,          //!< a bug: an unexpected exception
  Usage = 2,             //!< bad command line (unknown flag, missing argument)
  Config = 3,            //!< unknown configuration key, wrong type, value out of range
  InputNotFound = 4,     //!< an input file or folder does not exist
  InputUnreadable = 5,   //!< an input exists but cannot be read: permissions, truncated, wrong or unknown format
  InvalidExam = 6,       //!< the exam's content is unusable: 2-D, bad spacing/direction, unsupported pixel type
  InvalidDicom = 7,      //!< DICOM series problems: empty folder, mixed series, missing slices, tilt, modality
  InvalidSeeds = 8,      //!< seeds outside the volume, NaN, too close to the border, in air, malformed seed file
  OutputError = 9,       //!< the output folder cannot be created or written
  PreconditionFailed = 10, //!< a stage was run without what it needs (a pipeline wiring error)
  SolverError = 11,      //!< a numerical solver failed
  TopologyError = 12,    //!< a mesh violates a topological invariant
  Cancelled = 13,        //!< interrupted (SIGINT/SIGTERM) or cancelled through the API
  BatchIncomplete = 14,  //!< psmesh batch / evaluate --cases: at least one exam or job failed (the others finished)
  ResourceLimit = 15,    //!< the run would need, or came to need, more memory than --max-memory allows
  Timeout = 16,          //!< the run took longer than --timeout
};

class Error : public std::runtime_error {
 public:
  Error(ExitCode code, const std::string& what) : std::runtime_error(what), code_(code) {}
  ExitCode code() const { return code_; }
  int exit_code() const { return static_cast<int>(code_); }

 private:
  ExitCode code_;
};

#define PSM_DEFINE_ERROR(Name, Code) \
  class Name : public Error {        \
   public:                           \
    explicit Name(const std::string& what) : Error(ExitCode::Code, what) {} \
  };

PSM_DEFINE_ERROR(UsageError, Usage)
PSM_DEFINE_ERROR(ConfigError, Config)
PSM_DEFINE_ERROR(InputNotFound, InputNotFound)
PSM_DEFINE_ERROR(IoError, InputUnreadable)
PSM_DEFINE_ERROR(InvalidExam, InvalidExam)
PSM_DEFINE_ERROR(InvalidDicom, InvalidDicom)
PSM_DEFINE_ERROR(InvalidSeeds, InvalidSeeds)
PSM_DEFINE_ERROR(OutputError, OutputError)
PSM_DEFINE_ERROR(PreconditionError, PreconditionFailed)
PSM_DEFINE_ERROR(SolverError, SolverError)
PSM_DEFINE_ERROR(TopologyError, TopologyError)
PSM_DEFINE_ERROR(Cancelled, Cancelled)
PSM_DEFINE_ERROR(ResourceLimitError, ResourceLimit)
PSM_DEFINE_ERROR(TimeoutError, Timeout)
//! A programming error inside psmesh (violated internal invariant); maps to ExitCode::Internal.
PSM_DEFINE_ERROR(InternalError, Internal)
//! Generic invalid argument to a library function (not tied to a user input class).
PSM_DEFINE_ERROR(InvalidInput, Config)

#undef PSM_DEFINE_ERROR

//! Short name of an exit code ("invalid-seeds"), used in reports and the README table.
const char* exit_code_name(ExitCode code);

}  // namespace psm
