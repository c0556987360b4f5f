# An example GitHub Actions workflow for a team that flies Kestrel's emulated topology in
# its own CI: build, fly the paper's three cases in lockstep (bit-exact, no real-time
# privileges needed), publish the JUnit reports, and keep the logs and figures.
# Copy it to .github/workflows/kestrel.yml in your repository.
name: kestrel
on: [push, pull_request]

jobs:
  fly:
    runs-on: ubuntu-24.04
    steps:
      - uses: actions/checkout@v4
      - uses: dtolnay/rust-toolchain@stable
      - name: Install what Kestrel needs
        run: bash tools/scripts/install-deps.sh
      - name: Build
        run: cargo build --release
      - name: Fly cases 1-3 in lockstep
        run: |
          mkdir -p out
          for c in case1 case2_pd case3; do
            ./target/release/kestrel up config/$c.toml --mode lockstep \
              --instance ci-$c --log out/$c.mcap --json out/$c.json --junit out/$c.junit.xml
          done
      - name: Figures like the paper's
        if: always()
        run: |
          for c in case1 case2_pd case3; do
            ./target/release/kestrel plot out/$c.mcap --out out/figs-$c
          done
      - name: Publish the JUnit reports
        if: always()
        uses: mikepenz/action-junit-report@v4
        with:
          report_paths: out/*.junit.xml
      - name: Keep the logs and figures
        if: always()
        uses: actions/upload-artifact@v4
        with:
          name: kestrel-flights
          path: out/
