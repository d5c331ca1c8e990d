tracker:
  name: grid
  grid: {translation_steps: [3, 3, 3], rotation_steps: [3, 3, 3], distance_map: {parallel: false}}
  mask: {reference_gaps: [1, 2]}
