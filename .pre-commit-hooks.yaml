# skydesign certify on the staged GraphML networks: one call for all of them (one line per file, the
# worst exit code). Options in `args` (e.g. [--method, exact, --r-a, "3"]); parameters also from the
# project's skydesign.toml or [tool.skydesign] in pyproject.toml.
- id: skydesign-certify
  name: skydesign certify
  description: Certify sky-highway networks (GraphML) by the paper's conditions and the exact clearance.
  entry: skydesign certify
  language: python
  files: \.graphml$
  types: [file]
  require_serial: true
