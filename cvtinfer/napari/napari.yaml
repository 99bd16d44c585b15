name: cvtinfer
display_name: cvtinfer
contributions:
  commands:
    - id: cvtinfer.get_reader
      python_name: cvtinfer.napari.reader:get_reader
      title: Open a cvtinfer network or analysis
    - id: cvtinfer.analyze_widget
      python_name: cvtinfer.napari.widget:analyze_widget
      title: Infer stretch and phase (cvtinfer analyze)
    - id: cvtinfer.sample_raw
      python_name: cvtinfer.napari.sample:sample_raw
      title: Load the synthetic junction micrograph
    - id: cvtinfer.sample_mdck
      python_name: cvtinfer.napari.sample:sample_mdck
      title: Load the MDCK composite
  readers:
    - command: cvtinfer.get_reader
      filename_patterns: ["*_network.npz", "*.json"]
      accepts_directories: false
  widgets:
    - command: cvtinfer.analyze_widget
      display_name: cvtinfer analyze
  sample_data:
    - key: synthetic_raw
      display_name: Synthetic junction micrograph (p0 = 3.85, e = 0.15)
      command: cvtinfer.sample_raw
    - key: mdck
      display_name: MDCK monolayer (composite, MIT)
      command: cvtinfer.sample_mdck
