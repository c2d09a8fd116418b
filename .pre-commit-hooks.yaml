- id: skydesign-certify
  name: skydesign certify
  description: Certify sky-highway networks (GraphML) by the paper's conditions and the exact clearance.
  entry: skydesign certify
  language: python
  files: \.graphml$
  types: [file]
