#include "pipeline/cli/cli.h"

int main(int argc, char** argv) { return psm::cli::main(argc, argv); }
