#pragma once
// The psmesh command line. Thin: parses argv into PipelineInputs + Config and calls the library.
namespace psm::cli {

//! Runs the CLI; returns the process exit code (see psm::ExitCode and README.md).
int main(int argc, char** argv);

}  // namespace psm::cli
