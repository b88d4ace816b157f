# push-sweep.toml's robustness sweep sharded over GitHub-hosted runners, then merged into one
# report. To use it, copy it to .github/workflows/ and start it from the Actions tab.
#
# The number of shards is the matrix's size: job-total follows it, so changing the list below is
# the only edit (there is no `shards` input because a static matrix cannot be sized by one).
name: robustness sweep

on:
  workflow_dispatch:
    inputs:
      trials:
        description: Trials in the whole sweep (all shards together)
        type: number
        default: 1000
      seed:
        description: The sweep's seed (trial i's parameters depend only on the seed and i)
        type: number
        default: 1

permissions:
  contents: read

env:
  SWEEP: scenarios/sweeps/push-sweep.toml
  OUT: sweep-out
  # The project builds with no system library; this makes any crate that asks for one fail.
  PKG_CONFIG: "false"

jobs:
  sweep:
    runs-on: ubuntu-latest
    timeout-minutes: 120
    strategy:
      # A failed shard must not cancel the others: rerunning only it resumes the sweep.
      fail-fast: false
      matrix:
        shard: [0, 1, 2, 3, 4, 5, 6, 7]
    steps:
      - uses: actions/checkout@v4
      - name: Build the runner
        run: |
          cargo build --release --locked -p tandem-scenarios
          echo "$GITHUB_WORKSPACE/target/release" >> "$GITHUB_PATH"
      - name: Run this shard
        shell: bash
        env:
          # Trial i runs on the shard i % total: every trial runs once over the matrix.
          TANDEM_SHARD: ${{ strategy.job-index }}/${{ strategy.job-total }}
          TRIALS: ${{ inputs.trials }}
          SEED: ${{ inputs.seed }}
        run: |
          shard="${TANDEM_SHARD%%/*}"
          tandem-scenarios sweep "${SWEEP:-scenarios/sweeps/push-sweep.toml}" \
            --trials "${TRIALS:-1000}" --seed "${SEED:-1}" --jobs "$(nproc)" \
            --out "${OUT:-sweep-out}/shard-${shard}"
      - uses: actions/upload-artifact@v4
        with:
          name: sweep-shard-${{ strategy.job-index }}
          path: ${{ env.OUT }}/shard-${{ strategy.job-index }}
      # One copy of the runner for the merge job, rather than a second release build there.
      - if: strategy.job-index == 0
        uses: actions/upload-artifact@v4
        with:
          name: tandem-scenarios-runner
          path: target/release/tandem-scenarios

  merge:
    # Only when every shard succeeded: a table missing a shard would be silently partial.
    needs: sweep
    runs-on: ubuntu-latest
    steps:
      - uses: actions/download-artifact@v4
        with:
          pattern: sweep-shard-*
          # One folder per shard (shards/sweep-shard-<i>/), as sweep-merge takes them.
          merge-multiple: false
          path: shards
      - uses: actions/download-artifact@v4
        with:
          name: tandem-scenarios-runner
          path: bin
      - name: Merge the shards
        run: |
          # Artifacts do not keep the executable bit.
          chmod +x bin/tandem-scenarios
          PATH="$PWD/bin:$PATH"
          tandem-scenarios sweep-merge shards/*/ --out "$OUT/merged"
      - uses: actions/upload-artifact@v4
        with:
          name: sweep-report
          path: ${{ env.OUT }}/merged
