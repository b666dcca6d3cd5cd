# Build and test wheels with cibuildwheel on Linux, macOS and Windows (configuration in
# pyproject.toml [tool.cibuildwheel]). Not run in this repository's own CI.
name: wheels
on: [workflow_dispatch]
jobs:
  wheels:
    runs-on: ${{ matrix.os }}
    strategy:
      matrix:
        os: [ubuntu-latest, macos-latest, windows-latest]
    steps:
      - uses: actions/checkout@v4
      - uses: pypa/cibuildwheel@v2.22
      - uses: actions/upload-artifact@v4
        with:
          name: wheels-${{ matrix.os }}
          path: wheelhouse/*.whl
