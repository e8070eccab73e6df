# A small spinal network of the upstream topology: RTL simulation of one inference is fast.
network:
  d_in: 64
  hidden: 128
  blocks: 2
  integrator: 128
  d_out: 7
  timesteps: 4
  residual: false
  layer_norm: true
  persistent_state: false
numerics:
  input_bits: 8
  weight_bits: 8
  membrane_bits: 24
  beta_frac_bits: 12
  gain_bits: 16
  rsqrt_frac_bits: 8
  input_clip_percentile: 99.99
  membrane_headroom_bits: 2
array:
  columns: 16
  clock_mhz: 20.0
