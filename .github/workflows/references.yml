# For instructors who host the grader on GitHub: the reference regression gate on every push
# and pull request (the same commands CI runs through `make test`).
name: references
on: [push, pull_request]
jobs:
  references:
    runs-on: ubuntu-24.04
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
      - name: Mesa EGL (llvmpipe)
        run: sudo apt-get update && sudo apt-get install -y --no-install-recommends libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1
      - name: Install
        run: make .venv/bin/grader
      - name: Reference goldens
        # a different Mesa build than the goldens' own: the LSB tolerances of goldens/manifest.json apply
        run: .venv/bin/grader refs check --out refs-failures
      - name: Calibration gate
        run: .venv/bin/grader calibrate --check
      - name: Course assets (when the repository's secrets folder provides them)
        if: ${{ env.GRADER_ASSETS != '' }}
        run: |
          .venv/bin/grader refs check --assets "$GRADER_ASSETS" --out refs-failures
          .venv/bin/grader calibrate --check --assets "$GRADER_ASSETS"
      - uses: actions/upload-artifact@v4
        if: failure()
        with:
          name: refs-failures
          path: refs-failures/
