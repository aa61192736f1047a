#!/usr/bin/env bash
# The longer fuzzing run (issue 9): each target in turn for SECONDS (default 60) on a copy of its corpus in the build
# folder, one job, nice, with the same limits as the ctest runs. Prints per target the executions (libFuzzer's final
# stat::number_of_executed_units), the coverage (last "cov:") and the crashes (artifacts written).
#
# usage: fuzz/run_fuzz.sh [SECONDS] [TARGET...]      targets without the fuzz_ prefix; default: all ten
# environment: BUILD (default build-fuzz next to this repository's top level: the folder configured with
#   -DPSMESH_BUILD_FUZZ=ON and built with `ninja psmesh_fuzz_targets`), EXTRA_SEEDS (a folder made by
#   fuzz/seed_from_shared_data.sh: its <target>/ subfolders are added to the corpus copies), FUZZ_FLAGS (more libFuzzer
#   flags, e.g. -only_ascii=1).
# Results: $BUILD/fuzz/run/<target>/{corpus,artifacts,log.txt}; crash inputs are artifacts/crash-*, leak-*, oom-*,
# timeout-*. Keep each real finding in fuzz/regressions/<target>/ once fixed. Exit status 1 when any target crashed.
set -uo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
seconds="${1:-60}"
[ $# -gt 0 ] && shift
targets=("$@")
[ ${#targets[@]} -eq 0 ] && targets=(seeds_markups seeds_csv seed_arg config batch_manifest stage_state
                                     exam_nifti exam_nrrd exam_mha exam_dicom)
build="${BUILD:-$here/../build-fuzz}"
limits=(-rss_limit_mb=2048 -malloc_limit_mb=1024 -timeout=10)
# Third-party leaks on error paths (ITK's NrrdIO, MetaIO) are suppressed, as in the ctest runs.
export LSAN_OPTIONS="suppressions=$here/lsan.supp:print_suppressions=0" UBSAN_OPTIONS=print_stacktrace=1

dict_of() {
  case "$1" in
    seeds_markups|seeds_csv|seed_arg) echo seeds ;;
    config|batch_manifest) echo config ;;
    exam_nifti) echo nifti ;; exam_nrrd) echo nrrd ;; exam_mha) echo mha ;; exam_dicom) echo dicom ;;
    *) echo "" ;;
  esac
}

status=0
printf '%-16s %12s %8s %8s  %s\n' target executions cov crashes artifacts
for t in "${targets[@]}"; do
  exe="$build/fuzz/fuzz_$t"
  if [ ! -x "$exe" ]; then
    echo "run_fuzz.sh: $exe not built (ninja -C $build psmesh_fuzz_targets)" >&2
    status=1
    continue
  fi
  work="$build/fuzz/run/$t"
  rm -rf "$work/corpus"
  mkdir -p "$work/corpus" "$work/artifacts"
  cp "$here/corpus/$t/"* "$work/corpus/"
  if [ -n "${EXTRA_SEEDS:-}" ] && [ -d "$EXTRA_SEEDS/$t" ]; then cp "$EXTRA_SEEDS/$t/"* "$work/corpus/" 2>/dev/null; fi
  before=$(ls "$work/artifacts" | wc -l)
  d="$(dict_of "$t")"
  dict=()
  [ -n "$d" ] && dict=(-dict="$here/dict/$d.dict")
  # One process (the equivalent of -jobs=1 without its fuzz-0.log indirection); it stops after SECONDS or at the first
  # crash, leak or over-limit allocation.
  (cd "$work" && nice "$exe" -max_total_time="$seconds" "${limits[@]}" "${dict[@]}" -print_final_stats=1 \
      -artifact_prefix="$work/artifacts/" ${FUZZ_FLAGS:-} "$work/corpus" > "$work/log.txt" 2>&1)
  rc=$?
  execs=$(grep -ao 'stat::number_of_executed_units: *[0-9]*' "$work/log.txt" | tail -1 | grep -o '[0-9]*$')
  cov=$(grep -ao 'cov: [0-9]*' "$work/log.txt" | tail -1 | grep -o '[0-9]*$')
  after=$(ls "$work/artifacts" | wc -l)
  crashes=$((after - before))
  [ $rc -ne 0 ] || [ $crashes -gt 0 ] && status=1
  printf '%-16s %12s %8s %8s  %s\n' "$t" "${execs:-?}" "${cov:-?}" "$crashes" \
    "$( [ $crashes -gt 0 ] && ls -t "$work/artifacts" | head -"$crashes" | tr '\n' ' ')"
  [ $rc -ne 0 ] && grep -a -m3 -E 'ERROR|FINDING|SUMMARY' "$work/log.txt" | sed 's/^/    /'
done
exit $status
