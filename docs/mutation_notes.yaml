# Dispositions of the mutants `make mutation` found alive (docs/mutation.md), merged in by
# bench/mutation.py. One entry per mutant, matched by module, function and the changed line
# (`minus`: the original line, `plus`: the mutant's, both stripped, as in the report);
# `disposition` is "killed by <test>" for a survivor a new test now kills, otherwise why
# the mutant cannot or need not be killed (equivalent, unreachable, cosmetic).

# -- neurovla_host/reflex.py -------------------------------------------------------------
- module: neurovla_host/reflex.py
  function: _departure
  minus: 'start = np.searchsorted(times, times - baseline_s, side="left")'
  plus: 'start = np.searchsorted(times, times - baseline_s, )'
  disposition: equivalent (side="left" is searchsorted's default)
- module: neurovla_host/reflex.py
  function: _departure
  minus: 'mean = np.where(count > 0, (csum[end] - csum[start]) / np.maximum(count, 1), force)'
  plus: 'mean = np.where(count >= 0, (csum[end] - csum[start]) / np.maximum(count, 1), force)'
  disposition: killed by tests/test_reflex.py::test_a_force_held_from_the_first_row_is_no_spike
- module: neurovla_host/reflex.py
  function: dataset_reflexes
  minus: 'times = np.arange(len(cols["timestamp"]), dtype=np.float64) / dataset.fps'
  plus: 'times = np.arange(len(cols["timestamp"]), dtype=None) / dataset.fps'
  disposition: equivalent (an integer arange divided by the float fps is float64 all the same)
- module: neurovla_host/reflex.py
  function: dataset_reflexes
  minus: 'times = np.arange(len(cols["timestamp"]), dtype=np.float64) / dataset.fps'
  plus: 'times = np.arange(len(cols["timestamp"]), ) / dataset.fps'
  disposition: equivalent (an integer arange divided by the float fps is float64 all the same)
- module: neurovla_host/reflex.py
  function: dataset_reflexes
  minus: '**options)'
  plus: ')'
  disposition: killed by tests/test_reflex.py::test_dataset_reflexes_passes_its_options_on
- module: neurovla_host/reflex.py
  function: reflex_latencies
  minus: 'a_times = times if action_times is None else _times("action_times", action_times)'
  plus: 'a_times = times if action_times is None else _times(None, action_times)'
  disposition: killed by tests/test_reflex.py::test_bad_action_times_are_named
- module: neurovla_host/reflex.py
  function: reflex_latencies
  minus: 'a_times = times if action_times is None else _times("action_times", action_times)'
  plus: 'a_times = times if action_times is None else _times("XXaction_timesXX", action_times)'
  disposition: killed by tests/test_reflex.py::test_bad_action_times_are_named
- module: neurovla_host/reflex.py
  function: reflex_latencies
  minus: 'a_times = times if action_times is None else _times("action_times", action_times)'
  plus: 'a_times = times if action_times is None else _times("ACTION_TIMES", action_times)'
  disposition: killed by tests/test_reflex.py::test_bad_action_times_are_named
- module: neurovla_host/reflex.py
  function: reflex_latencies
  minus: 'given = np.asarray(normal, dtype=np.float64).reshape(-1)'
  plus: 'given = np.asarray(normal, dtype=np.float64).reshape(None)'
  disposition: killed by tests/test_reflex.py::test_a_given_normal_of_any_length_and_shape_is_its_direction
- module: neurovla_host/reflex.py
  function: reflex_latencies
  minus: 'given = np.asarray(normal, dtype=np.float64).reshape(-1)'
  plus: 'given = np.asarray(normal, dtype=None).reshape(-1)'
  disposition: equivalent for numbers (an integer normal becomes float64 at the division by its norm)
- module: neurovla_host/reflex.py
  function: reflex_latencies
  minus: 'given = np.asarray(normal, dtype=np.float64).reshape(-1)'
  plus: 'given = np.asarray(normal, ).reshape(-1)'
  disposition: equivalent for numbers (an integer normal becomes float64 at the division by its norm)
- module: neurovla_host/reflex.py
  function: reflex_latencies
  minus: 'given = np.asarray(normal, dtype=np.float64).reshape(-1)'
  plus: 'given = np.asarray(normal, dtype=np.float64).reshape(-2)'
  disposition: equivalent (numpy takes any negative size as "the rest", like -1)
- module: neurovla_host/reflex.py
  function: reflex_latencies
  minus: 'if given.shape != (3,) or not np.isfinite(given).all() or \'
  plus: 'if given.shape != (3,) or not np.isfinite(given).all() and not np.linalg.norm(given) > 0:'
  disposition: killed by tests/test_reflex.py::test_a_given_normal_must_be_a_finite_non_zero_3_vector
- module: neurovla_host/reflex.py
  function: reflex_latencies
  minus: 'if given.shape != (3,) or not np.isfinite(given).all() or \'
  plus: 'if given.shape != (3,) and not np.isfinite(given).all() or \'
  disposition: killed by tests/test_reflex.py::test_a_given_normal_must_be_a_finite_non_zero_3_vector
- module: neurovla_host/reflex.py
  function: reflex_latencies
  minus: 'not np.linalg.norm(given) > 0:'
  plus: 'not np.linalg.norm(given) >= 0:'
  disposition: killed by tests/test_reflex.py::test_a_given_normal_must_be_a_finite_non_zero_3_vector
- module: neurovla_host/reflex.py
  function: reflex_latencies
  minus: 'not np.linalg.norm(given) > 0:'
  plus: 'not np.linalg.norm(given) > 1:'
  disposition: killed by tests/test_reflex.py::test_a_given_normal_of_any_length_and_shape_is_its_direction
- module: neurovla_host/reflex.py
  function: reflex_latencies
  minus: 'raise InputError(f"normal must be a finite non-zero 3-vector, not {normal!r}")'
  plus: 'raise InputError(None)'
  disposition: killed by tests/test_reflex.py::test_a_given_normal_must_be_a_finite_non_zero_3_vector
- module: neurovla_host/reflex.py
  function: reflex_latencies
  minus: 'for row, measured, peak in spike_onsets(times, wrench, threshold, baseline_s, refractory_s):'
  plus: 'for row, measured, peak in spike_onsets(times, wrench, threshold, baseline_s, ):'
  disposition: killed by tests/test_reflex.py::test_reflex_latencies_passes_the_refractory_time_on

# -- spinal_hw/cycle_model.py ------------------------------------------------------------
- module: spinal_hw/cycle_model.py
  function: performance
  minus: 'per_layer = layer_cycle_table(hw, active_inputs, nonzero_inputs).astype(np.float64)'
  plus: 'per_layer = layer_cycle_table(hw, active_inputs, nonzero_inputs).astype(None)'
  disposition: equivalent (astype(None) is float64, numpy's default dtype)
- module: spinal_hw/cycle_model.py
  function: performance
  minus: 'strict=True)])'
  plus: 'strict=None)])'
  disposition: equivalent (both columns come from arrays of the same batch, so strict only guards a mismatch no caller can make)
- module: spinal_hw/cycle_model.py
  function: performance
  minus: 'strict=True)])'
  plus: ')])'
  disposition: equivalent (both columns come from arrays of the same batch, so strict only guards a mismatch no caller can make)
- module: spinal_hw/cycle_model.py
  function: performance
  minus: 'strict=True)])'
  plus: 'strict=False)])'
  disposition: equivalent (both columns come from arrays of the same batch, so strict only guards a mismatch no caller can make)
- module: spinal_hw/cycle_model.py
  function: performance
  minus: 'u = nonzero_inputs[:, layer.index].sum(axis=-1) * layer.n_out'
  plus: 'u = nonzero_inputs[:, layer.index].sum(axis=+1) * layer.n_out'
  disposition: equivalent (the operand is [N, T], so axis 1 is axis -1)

# -- later survivors (reflex input checks, cycle model) ----------------------------------
- module: neurovla_host/reflex.py
  function: _rows
  minus: x = np.asarray(x, dtype=np.float64)
  plus: x = np.asarray(x, dtype=None)
  disposition: equivalent for numbers (the arithmetic after it is float64 all the same)
- module: neurovla_host/reflex.py
  function: _rows
  minus: x = np.asarray(x, dtype=np.float64)
  plus: x = np.asarray(x, )
  disposition: equivalent for numbers (the arithmetic after it is float64 all the same)
- module: neurovla_host/reflex.py
  function: _times
  minus: t = np.asarray(t, dtype=np.float64)
  plus: t = np.asarray(t, dtype=None)
  disposition: equivalent for numbers (the arithmetic after it is float64 all the same)
- module: neurovla_host/reflex.py
  function: _times
  minus: t = np.asarray(t, dtype=np.float64)
  plus: t = np.asarray(t, )
  disposition: equivalent for numbers (the arithmetic after it is float64 all the same)
- module: neurovla_host/reflex.py
  function: _times
  minus: 'if t.ndim != 1 or not len(t):'
  plus: 'if t.ndim != 1 and not len(t):'
  disposition: killed by tests/test_reflex.py::test_bad_times_are_named_with_the_first_bad_row
- module: neurovla_host/reflex.py
  function: _times
  minus: raise InputError(f"{name} must be a non-empty 1-d array, not shape {list(t.shape)}")
  plus: raise InputError(None)
  disposition: killed by tests/test_reflex.py::test_bad_times_are_named_with_the_first_bad_row
- module: neurovla_host/reflex.py
  function: _times
  minus: raise InputError(f"{name} must be a non-empty 1-d array, not shape {list(t.shape)}")
  plus: raise InputError(f"{name} must be a non-empty 1-d array, not shape {list(None)}")
  disposition: killed by tests/test_reflex.py::test_bad_times_are_named_with_the_first_bad_row
- module: neurovla_host/reflex.py
  function: _times
  minus: raise InputError(f"{name} has non-finite values")
  plus: raise InputError(None)
  disposition: killed by tests/test_reflex.py::test_bad_times_are_named_with_the_first_bad_row
- module: neurovla_host/reflex.py
  function: _times
  minus: 'if (np.diff(t) <= 0).any():'
  plus: 'if (np.diff(t) < 0).any():'
  disposition: killed by tests/test_reflex.py::test_bad_times_are_named_with_the_first_bad_row
- module: neurovla_host/reflex.py
  function: _times
  minus: f"{int(np.flatnonzero(np.diff(t) <= 0)[0]) + 1} is not)")
  plus: f"{int(np.flatnonzero(np.diff(t) <= 0)[0]) - 1} is not)")
  disposition: killed by tests/test_reflex.py::test_bad_times_are_named_with_the_first_bad_row
- module: neurovla_host/reflex.py
  function: _times
  minus: f"{int(np.flatnonzero(np.diff(t) <= 0)[0]) + 1} is not)")
  plus: f"{int(np.flatnonzero(np.diff(t) < 0)[0]) + 1} is not)")
  disposition: killed by tests/test_reflex.py::test_bad_times_are_named_with_the_first_bad_row
- module: neurovla_host/reflex.py
  function: _times
  minus: f"{int(np.flatnonzero(np.diff(t) <= 0)[0]) + 1} is not)")
  plus: f"{int(np.flatnonzero(np.diff(t) <= 1)[0]) + 1} is not)")
  disposition: killed by tests/test_reflex.py::test_bad_times_are_named_with_the_first_bad_row
- module: neurovla_host/reflex.py
  function: _times
  minus: f"{int(np.flatnonzero(np.diff(t) <= 0)[0]) + 1} is not)")
  plus: f"{int(np.flatnonzero(np.diff(t) <= 0)[1]) + 1} is not)")
  disposition: killed by tests/test_reflex.py::test_bad_times_are_named_with_the_first_bad_row
- module: neurovla_host/reflex.py
  function: _times
  minus: f"{int(np.flatnonzero(np.diff(t) <= 0)[0]) + 1} is not)")
  plus: f"{int(np.flatnonzero(np.diff(t) <= 0)[0]) + 2} is not)")
  disposition: killed by tests/test_reflex.py::test_bad_times_are_named_with_the_first_bad_row
- module: neurovla_host/reflex.py
  function: spike_onsets
  minus: times = _times("times", times)
  plus: times = _times(None, times)
  disposition: killed by tests/test_reflex.py::test_bad_times_are_named_with_the_first_bad_row
- module: neurovla_host/reflex.py
  function: spike_onsets
  minus: times = _times("times", times)
  plus: times = _times("XXtimesXX", times)
  disposition: killed by tests/test_reflex.py::test_bad_times_are_named_with_the_first_bad_row
- module: neurovla_host/reflex.py
  function: spike_onsets
  minus: times = _times("times", times)
  plus: times = _times("TIMES", times)
  disposition: killed by tests/test_reflex.py::test_bad_times_are_named_with_the_first_bad_row
- module: neurovla_host/reflex.py
  function: spike_onsets
  minus: 'if not threshold > 0 or not baseline_s > 0 or refractory_s < 0:'
  plus: 'if not threshold > 0 or not baseline_s > 0 and refractory_s < 0:'
  disposition: killed by tests/test_reflex.py::test_detector_options_are_checked
- module: neurovla_host/reflex.py
  function: spike_onsets
  minus: 'if not threshold > 0 or not baseline_s > 0 or refractory_s < 0:'
  plus: 'if not threshold > 1 or not baseline_s > 0 or refractory_s < 0:'
  disposition: killed by tests/test_reflex.py::test_detector_options_are_checked
- module: neurovla_host/reflex.py
  function: spike_onsets
  minus: 'if not threshold > 0 or not baseline_s > 0 or refractory_s < 0:'
  plus: 'if not threshold > 0 or not baseline_s >= 0 or refractory_s < 0:'
  disposition: killed by tests/test_reflex.py::test_detector_options_are_checked
- module: neurovla_host/reflex.py
  function: spike_onsets
  minus: quiet_since_last = True
  plus: quiet_since_last = None
  disposition: 'equivalent (row 0 has no earlier rows, so its departure is 0 N, below half any positive threshold: the detector is armed at row 0 whatever the initial value)'
- module: neurovla_host/reflex.py
  function: spike_onsets
  minus: quiet_since_last = True
  plus: quiet_since_last = False
  disposition: 'equivalent (row 0 has no earlier rows, so its departure is 0 N, below half any positive threshold: the detector is armed at row 0 whatever the initial value)'
- module: neurovla_host/reflex.py
  function: spike_onsets
  minus: quiet_since_last = False
  plus: quiet_since_last = None
  disposition: equivalent (None and False are both false to the `and` that reads it)
- module: neurovla_host/reflex.py
  function: spike_onsets
  minus: 'if size[t] > threshold and quiet_since_last and times[t] - last >= refractory_s:'
  plus: 'if size[t] > threshold and quiet_since_last and times[t] - last > refractory_s:'
  disposition: killed by tests/test_reflex.py::test_the_peak_is_taken_over_the_refractory_window_and_a_spike_at_its_end_is_new
- module: neurovla_host/reflex.py
  function: spike_onsets
  minus: window = (times >= times[t]) & (times < times[t] + max(refractory_s, 1e-12))
  plus: window = None
  disposition: killed by tests/test_reflex.py::test_the_peak_is_taken_over_the_refractory_window_and_a_spike_at_its_end_is_new
- module: neurovla_host/reflex.py
  function: spike_onsets
  minus: window = (times >= times[t]) & (times < times[t] + max(refractory_s, 1e-12))
  plus: window = (times >= times[t]) | (times < times[t] + max(refractory_s, 1e-12))
  disposition: killed by tests/test_reflex.py::test_the_peak_is_taken_over_the_refractory_window_and_a_spike_at_its_end_is_new
- module: neurovla_host/reflex.py
  function: spike_onsets
  minus: window = (times >= times[t]) & (times < times[t] + max(refractory_s, 1e-12))
  plus: window = (times >= times[t]) & (times <= times[t] + max(refractory_s, 1e-12))
  disposition: killed by tests/test_reflex.py::test_the_peak_is_taken_over_the_refractory_window_and_a_spike_at_its_end_is_new
- module: neurovla_host/reflex.py
  function: spike_onsets
  minus: window = (times >= times[t]) & (times < times[t] + max(refractory_s, 1e-12))
  plus: window = (times >= times[t]) & (times < times[t] + max(refractory_s, 1.000000000001))
  disposition: killed by tests/test_reflex.py::test_the_peak_is_taken_over_the_refractory_window_and_a_spike_at_its_end_is_new
- module: spinal_hw/cycle_model.py
  function: _row_counts
  minus: return np.full(hw.rows, int(active_inputs))
  plus: return np.full(None, int(active_inputs))
  disposition: killed by tests/test_cycle_model.py::test_row_parallel_without_per_step_counts_takes_every_row_to_list_every_input
- module: spinal_hw/cycle_model.py
  function: _row_counts
  minus: return np.full(hw.rows, int(active_inputs))
  plus: return np.full(hw.rows, None)
  disposition: killed by tests/test_cycle_model.py::test_row_parallel_without_per_step_counts_takes_every_row_to_list_every_input
- module: spinal_hw/cycle_model.py
  function: _row_counts
  minus: return np.full(hw.rows, int(active_inputs))
  plus: return np.full(int(active_inputs))
  disposition: killed by tests/test_cycle_model.py::test_row_parallel_without_per_step_counts_takes_every_row_to_list_every_input
- module: spinal_hw/cycle_model.py
  function: _row_counts
  minus: return np.full(hw.rows, int(active_inputs))
  plus: return np.full(hw.rows, )
  disposition: killed by tests/test_cycle_model.py::test_row_parallel_without_per_step_counts_takes_every_row_to_list_every_input
- module: spinal_hw/cycle_model.py
  function: _row_counts
  minus: return np.full(hw.rows, int(active_inputs))
  plus: return np.full(hw.rows, int(None))
  disposition: killed by tests/test_cycle_model.py::test_row_parallel_without_per_step_counts_takes_every_row_to_list_every_input
- module: spinal_hw/cycle_model.py
  function: _row_counts
  minus: return np.asarray(nonzero, dtype=np.int64).reshape(hw.rows)
  plus: return np.asarray(nonzero, dtype=np.int64).reshape(None)
  disposition: equivalent (every caller passes the per-step counts of one layer, already of shape [T])
- module: spinal_hw/cycle_model.py
  function: _row_counts
  minus: return np.asarray(nonzero, dtype=np.int64).reshape(hw.rows)
  plus: return np.asarray(nonzero, dtype=None).reshape(hw.rows)
  disposition: equivalent (the counts are the golden model's int64 arrays; their max and sum are the same)
- module: spinal_hw/cycle_model.py
  function: _row_counts
  minus: return np.asarray(nonzero, dtype=np.int64).reshape(hw.rows)
  plus: return np.asarray(nonzero, ).reshape(hw.rows)
  disposition: equivalent (the counts are the golden model's int64 arrays; their max and sum are the same)
- module: spinal_hw/cycle_model.py
  function: expected_counters
  minus: '"weight_reads": np.zeros(len(active), dtype=np.int64),'
  plus: '"weight_reads": np.zeros(len(active), dtype=None),'
  disposition: killed by tests/test_cycle_model.py::test_expected_counters_are_integer_counts
- module: spinal_hw/cycle_model.py
  function: expected_counters
  minus: '"weight_reads": np.zeros(len(active), dtype=np.int64),'
  plus: '"weight_reads": np.zeros(len(active), ),'
  disposition: killed by tests/test_cycle_model.py::test_expected_counters_are_integer_counts
- module: spinal_hw/cycle_model.py
  function: expected_counters
  minus: '"accumulates": np.zeros(len(active), dtype=np.int64),'
  plus: '"accumulates": np.zeros(len(active), dtype=None),'
  disposition: killed by tests/test_cycle_model.py::test_expected_counters_are_integer_counts
- module: spinal_hw/cycle_model.py
  function: expected_counters
  minus: '"accumulates": np.zeros(len(active), dtype=np.int64),'
  plus: '"accumulates": np.zeros(len(active), ),'
  disposition: killed by tests/test_cycle_model.py::test_expected_counters_are_integer_counts
- module: spinal_hw/cycle_model.py
  function: expected_counters
  minus: '"skipped_inputs": np.zeros(len(active), dtype=np.int64),'
  plus: '"skipped_inputs": np.zeros(len(active), dtype=None),'
  disposition: killed by tests/test_cycle_model.py::test_expected_counters_are_integer_counts
- module: spinal_hw/cycle_model.py
  function: expected_counters
  minus: '"skipped_inputs": np.zeros(len(active), dtype=np.int64),'
  plus: '"skipped_inputs": np.zeros(len(active), ),'
  disposition: killed by tests/test_cycle_model.py::test_expected_counters_are_integer_counts

# -- survivors of the first run (performance, read_ports), killed by tests/test_cycle_model.py
- module: spinal_hw/cycle_model.py
  function: performance
  minus: 'per_layer = layer_cycle_table(hw, active_inputs, nonzero_inputs).astype(np.float64)'
  plus: 'per_layer = layer_cycle_table(hw, active_inputs, None).astype(np.float64)'
  disposition: killed by tests/test_cycle_model.py::test_performance_is_the_roofline_of_its_definition
- module: spinal_hw/cycle_model.py
  function: performance
  minus: 'per_layer = layer_cycle_table(hw, active_inputs, nonzero_inputs).astype(np.float64)'
  plus: 'per_layer = layer_cycle_table(hw, active_inputs, ).astype(np.float64)'
  disposition: killed by tests/test_cycle_model.py::test_performance_is_the_roofline_of_its_definition
- module: spinal_hw/cycle_model.py
  function: performance
  minus: 'spiking_cycles = per_layer[:, 1:].sum(axis=1)'
  plus: 'spiking_cycles = per_layer[:, 1:].sum(axis=None)'
  disposition: killed by tests/test_cycle_model.py::test_performance_is_the_roofline_of_its_definition
- module: spinal_hw/cycle_model.py
  function: performance
  minus: 'spiking_cycles = per_layer[:, 1:].sum(axis=1)'
  plus: 'spiking_cycles = per_layer[:, 2:].sum(axis=1)'
  disposition: killed by tests/test_cycle_model.py::test_performance_is_the_roofline_of_its_definition
- module: spinal_hw/cycle_model.py
  function: performance
  minus: 'pes = hw.rows * hw.array.columns'
  plus: 'pes = hw.rows / hw.array.columns'
  disposition: killed by tests/test_cycle_model.py::test_performance_is_the_roofline_of_its_definition
- module: spinal_hw/cycle_model.py
  function: performance
  minus: 'reads = np.array([weight_row_reads(hw, layer, a, nz) for a, nz in'
  plus: 'reads = np.array([weight_row_reads(hw, layer, a, None) for a, nz in'
  disposition: killed by tests/test_cycle_model.py::test_performance_is_the_roofline_of_its_definition
- module: spinal_hw/cycle_model.py
  function: performance
  minus: 'reads = np.array([weight_row_reads(hw, layer, a, nz) for a, nz in'
  plus: 'reads = np.array([weight_row_reads(hw, layer, a, ) for a, nz in'
  disposition: killed by tests/test_cycle_model.py::test_performance_is_the_roofline_of_its_definition
- module: spinal_hw/cycle_model.py
  function: performance
  minus: 'u = nonzero_inputs[:, layer.index].sum(axis=-1) * layer.n_out'
  plus: 'u = nonzero_inputs[:, layer.index].sum(axis=-1) / layer.n_out'
  disposition: killed by tests/test_cycle_model.py::test_performance_is_the_roofline_of_its_definition
- module: spinal_hw/cycle_model.py
  function: performance
  minus: 'u = nonzero_inputs[:, layer.index].sum(axis=-1) * layer.n_out'
  plus: 'u = nonzero_inputs[:, layer.index].sum(axis=None) * layer.n_out'
  disposition: killed by tests/test_cycle_model.py::test_performance_is_the_roofline_of_its_definition
- module: spinal_hw/cycle_model.py
  function: performance
  minus: 'u = nonzero_inputs[:, layer.index].sum(axis=-1) * layer.n_out'
  plus: 'u = nonzero_inputs[:, layer.index].sum(axis=-2) * layer.n_out'
  disposition: killed by tests/test_cycle_model.py::test_performance_is_the_roofline_of_its_definition
- module: spinal_hw/cycle_model.py
  function: performance
  minus: 'useful += u'
  plus: 'useful = u'
  disposition: killed by tests/test_cycle_model.py::test_performance_is_the_roofline_of_its_definition
- module: spinal_hw/cycle_model.py
  function: performance
  minus: 'useful += u'
  plus: 'useful -= u'
  disposition: killed by tests/test_cycle_model.py::test_performance_is_the_roofline_of_its_definition
- module: spinal_hw/cycle_model.py
  function: performance
  minus: 'rows += reads * layer.tiles'
  plus: 'rows = reads * layer.tiles'
  disposition: killed by tests/test_cycle_model.py::test_performance_is_the_roofline_of_its_definition
- module: spinal_hw/cycle_model.py
  function: performance
  minus: 'rows += reads * layer.tiles'
  plus: 'rows -= reads * layer.tiles'
  disposition: killed by tests/test_cycle_model.py::test_performance_is_the_roofline_of_its_definition
- module: spinal_hw/cycle_model.py
  function: performance
  minus: 'rows += reads * layer.tiles'
  plus: 'rows += reads / layer.tiles'
  disposition: killed by tests/test_cycle_model.py::test_performance_is_the_roofline_of_its_definition
- module: spinal_hw/cycle_model.py
  function: performance
  minus: 'if layer.index > 0:'
  plus: 'if layer.index >= 0:'
  disposition: killed by tests/test_cycle_model.py::test_performance_is_the_roofline_of_its_definition
- module: spinal_hw/cycle_model.py
  function: performance
  minus: 'if layer.index > 0:'
  plus: 'if layer.index > 1:'
  disposition: killed by tests/test_cycle_model.py::test_performance_is_the_roofline_of_its_definition
- module: spinal_hw/cycle_model.py
  function: performance
  minus: 'spiking_useful += u'
  plus: 'spiking_useful = u'
  disposition: killed by tests/test_cycle_model.py::test_performance_is_the_roofline_of_its_definition
- module: spinal_hw/cycle_model.py
  function: performance
  minus: 'spiking_useful += u'
  plus: 'spiking_useful -= u'
  disposition: killed by tests/test_cycle_model.py::test_performance_is_the_roofline_of_its_definition
- module: spinal_hw/cycle_model.py
  function: performance
  minus: 'bound = np.maximum(useful / pes, rows / read_ports(hw))'
  plus: 'bound = np.maximum(useful * pes, rows / read_ports(hw))'
  disposition: killed by tests/test_cycle_model.py::test_performance_is_the_roofline_of_its_definition
- module: spinal_hw/cycle_model.py
  function: performance
  minus: 'bound = np.maximum(useful / pes, rows / read_ports(hw))'
  plus: 'bound = np.maximum(useful / pes, rows * read_ports(hw))'
  disposition: killed by tests/test_cycle_model.py::test_performance_is_the_roofline_of_its_definition
- module: spinal_hw/cycle_model.py
  function: performance
  minus: '"cycles_mean": float(cycles.mean()), "cycles_max": int(cycles.max()),'
  plus: '"XXcycles_meanXX": float(cycles.mean()), "cycles_max": int(cycles.max()),'
  disposition: killed by tests/test_cycle_model.py::test_performance_is_the_roofline_of_its_definition
- module: spinal_hw/cycle_model.py
  function: performance
  minus: '"cycles_mean": float(cycles.mean()), "cycles_max": int(cycles.max()),'
  plus: '"CYCLES_MEAN": float(cycles.mean()), "cycles_max": int(cycles.max()),'
  disposition: killed by tests/test_cycle_model.py::test_performance_is_the_roofline_of_its_definition
- module: spinal_hw/cycle_model.py
  function: performance
  minus: '"cycles_mean": float(cycles.mean()), "cycles_max": int(cycles.max()),'
  plus: '"cycles_mean": float(cycles.mean()), "XXcycles_maxXX": int(cycles.max()),'
  disposition: killed by tests/test_cycle_model.py::test_performance_is_the_roofline_of_its_definition
- module: spinal_hw/cycle_model.py
  function: performance
  minus: '"cycles_mean": float(cycles.mean()), "cycles_max": int(cycles.max()),'
  plus: '"cycles_mean": float(cycles.mean()), "CYCLES_MAX": int(cycles.max()),'
  disposition: killed by tests/test_cycle_model.py::test_performance_is_the_roofline_of_its_definition
- module: spinal_hw/cycle_model.py
  function: performance
  minus: '"roofline_cycles_mean": float(bound.mean()),'
  plus: '"XXroofline_cycles_meanXX": float(bound.mean()),'
  disposition: killed by tests/test_cycle_model.py::test_performance_is_the_roofline_of_its_definition
- module: spinal_hw/cycle_model.py
  function: performance
  minus: '"roofline_cycles_mean": float(bound.mean()),'
  plus: '"ROOFLINE_CYCLES_MEAN": float(bound.mean()),'
  disposition: killed by tests/test_cycle_model.py::test_performance_is_the_roofline_of_its_definition
- module: spinal_hw/cycle_model.py
  function: performance
  minus: '"cycles_over_roofline": float((cycles / bound).mean()),'
  plus: '"cycles_over_roofline": float((cycles * bound).mean()),'
  disposition: killed by tests/test_cycle_model.py::test_performance_is_the_roofline_of_its_definition
- module: spinal_hw/cycle_model.py
  function: performance
  minus: '"utilisation": float((useful / (pes * cycles)).mean()),'
  plus: '"utilisation": float((useful * (pes * cycles)).mean()),'
  disposition: killed by tests/test_cycle_model.py::test_performance_is_the_roofline_of_its_definition
- module: spinal_hw/cycle_model.py
  function: performance
  minus: '"utilisation": float((useful / (pes * cycles)).mean()),'
  plus: '"utilisation": float((useful / (pes / cycles)).mean()),'
  disposition: killed by tests/test_cycle_model.py::test_performance_is_the_roofline_of_its_definition
- module: spinal_hw/cycle_model.py
  function: performance
  minus: '"utilisation_spiking_layers": float((spiking_useful / (pes * spiking_cycles)).mean()),'
  plus: '"utilisation_spiking_layers": float((spiking_useful * (pes * spiking_cycles)).mean()),'
  disposition: killed by tests/test_cycle_model.py::test_performance_is_the_roofline_of_its_definition
- module: spinal_hw/cycle_model.py
  function: performance
  minus: '"utilisation_spiking_layers": float((spiking_useful / (pes * spiking_cycles)).mean()),'
  plus: '"utilisation_spiking_layers": float((spiking_useful / (pes / spiking_cycles)).mean()),'
  disposition: killed by tests/test_cycle_model.py::test_performance_is_the_roofline_of_its_definition
- module: spinal_hw/cycle_model.py
  function: performance
  minus: '"latency_ms_at_clock": float(cycles.mean() / (hw.array.clock_mhz * 1e3)),'
  plus: '"XXlatency_ms_at_clockXX": float(cycles.mean() / (hw.array.clock_mhz * 1e3)),'
  disposition: killed by tests/test_cycle_model.py::test_performance_is_the_roofline_of_its_definition
- module: spinal_hw/cycle_model.py
  function: performance
  minus: '"latency_ms_at_clock": float(cycles.mean() / (hw.array.clock_mhz * 1e3)),'
  plus: '"LATENCY_MS_AT_CLOCK": float(cycles.mean() / (hw.array.clock_mhz * 1e3)),'
  disposition: killed by tests/test_cycle_model.py::test_performance_is_the_roofline_of_its_definition
- module: spinal_hw/cycle_model.py
  function: performance
  minus: '"latency_ms_at_clock": float(cycles.mean() / (hw.array.clock_mhz * 1e3)),'
  plus: '"latency_ms_at_clock": float(cycles.mean() * (hw.array.clock_mhz * 1e3)),'
  disposition: killed by tests/test_cycle_model.py::test_performance_is_the_roofline_of_its_definition
- module: spinal_hw/cycle_model.py
  function: performance
  minus: '"latency_ms_at_clock": float(cycles.mean() / (hw.array.clock_mhz * 1e3)),'
  plus: '"latency_ms_at_clock": float(cycles.mean() / (hw.array.clock_mhz / 1e3)),'
  disposition: killed by tests/test_cycle_model.py::test_performance_is_the_roofline_of_its_definition
- module: spinal_hw/cycle_model.py
  function: performance
  minus: '"latency_ms_at_clock": float(cycles.mean() / (hw.array.clock_mhz * 1e3)),'
  plus: '"latency_ms_at_clock": float(cycles.mean() / (hw.array.clock_mhz * 1001.0)),'
  disposition: killed by tests/test_cycle_model.py::test_performance_is_the_roofline_of_its_definition
- module: spinal_hw/cycle_model.py
  function: performance
  minus: '"clock_mhz": hw.array.clock_mhz,'
  plus: '"XXclock_mhzXX": hw.array.clock_mhz,'
  disposition: killed by tests/test_cycle_model.py::test_performance_is_the_roofline_of_its_definition
- module: spinal_hw/cycle_model.py
  function: performance
  minus: '"clock_mhz": hw.array.clock_mhz,'
  plus: '"CLOCK_MHZ": hw.array.clock_mhz,'
  disposition: killed by tests/test_cycle_model.py::test_performance_is_the_roofline_of_its_definition
- module: spinal_hw/cycle_model.py
  function: read_ports
  minus: 'return 1 / hw.beats_per_row'
  plus: 'return 1 * hw.beats_per_row'
  disposition: killed by tests/test_cycle_model.py::test_read_ports_are_one_one_per_row_or_a_fraction_through_the_external_port
- module: spinal_hw/cycle_model.py
  function: read_ports
  minus: 'return 1 / hw.beats_per_row'
  plus: 'return 2 / hw.beats_per_row'
  disposition: killed by tests/test_cycle_model.py::test_read_ports_are_one_one_per_row_or_a_fraction_through_the_external_port
- module: spinal_hw/cycle_model.py
  function: read_ports
  minus: 'return hw.rows if hw.array.dataflow == "row_parallel" else 1'
  plus: 'return hw.rows if (hw.array.dataflow == "row_parallel") and False else 1'
  disposition: killed by tests/test_cycle_model.py::test_read_ports_are_one_one_per_row_or_a_fraction_through_the_external_port
- module: spinal_hw/cycle_model.py
  function: read_ports
  minus: 'return hw.rows if hw.array.dataflow == "row_parallel" else 1'
  plus: 'return hw.rows if (hw.array.dataflow == "row_parallel") or True else 1'
  disposition: killed by tests/test_cycle_model.py::test_read_ports_are_one_one_per_row_or_a_fraction_through_the_external_port
- module: spinal_hw/cycle_model.py
  function: read_ports
  minus: 'return hw.rows if hw.array.dataflow == "row_parallel" else 1'
  plus: 'return hw.rows if hw.array.dataflow != "row_parallel" else 1'
  disposition: killed by tests/test_cycle_model.py::test_read_ports_are_one_one_per_row_or_a_fraction_through_the_external_port
- module: spinal_hw/cycle_model.py
  function: read_ports
  minus: 'return hw.rows if hw.array.dataflow == "row_parallel" else 1'
  plus: 'return hw.rows if hw.array.dataflow == "XXrow_parallelXX" else 1'
  disposition: killed by tests/test_cycle_model.py::test_read_ports_are_one_one_per_row_or_a_fraction_through_the_external_port
- module: spinal_hw/cycle_model.py
  function: read_ports
  minus: 'return hw.rows if hw.array.dataflow == "row_parallel" else 1'
  plus: 'return hw.rows if hw.array.dataflow == "ROW_PARALLEL" else 1'
  disposition: killed by tests/test_cycle_model.py::test_read_ports_are_one_one_per_row_or_a_fraction_through_the_external_port
- module: spinal_hw/cycle_model.py
  function: read_ports
  minus: 'return hw.rows if hw.array.dataflow == "row_parallel" else 1'
  plus: 'return hw.rows if hw.array.dataflow == "row_parallel" else 2'
  disposition: killed by tests/test_cycle_model.py::test_read_ports_are_one_one_per_row_or_a_fraction_through_the_external_port

# -- cycle model (the rest) and hardware parameters ---------------------------------------
- module: spinal_hw/cycle_model.py
  function: active_rows
  minus: return layer.n_in if layer.index == 0 else int(active_inputs)
  plus: return layer.n_in if (layer.index == 0) and False else int(active_inputs)
  disposition: killed by tests/test_cycle_model.py::test_the_input_layer_is_dense_and_the_counts_default_to_the_worst_case
- module: spinal_hw/cycle_model.py
  function: expected_counters
  minus: 'for layer, r in zip(hw.layers, result.layers, strict=True):'
  plus: 'for layer, r in zip(hw.layers, result.layers, strict=None):'
  disposition: equivalent (the golden result has one entry per layer and per inference, so strict only guards a mismatch no caller can make)
- module: spinal_hw/cycle_model.py
  function: expected_counters
  minus: 'for layer, r in zip(hw.layers, result.layers, strict=True):'
  plus: 'for layer, r in zip(hw.layers, result.layers, ):'
  disposition: equivalent (the golden result has one entry per layer and per inference, so strict only guards a mismatch no caller can make)
- module: spinal_hw/cycle_model.py
  function: expected_counters
  minus: 'for layer, r in zip(hw.layers, result.layers, strict=True):'
  plus: 'for layer, r in zip(hw.layers, result.layers, strict=False):'
  disposition: equivalent (the golden result has one entry per layer and per inference, so strict only guards a mismatch no caller can make)
- module: spinal_hw/cycle_model.py
  function: expected_counters
  minus: for a, nz in zip(r.active_inputs, r.nonzero_inputs, strict=True)])
  plus: for a, nz in zip(r.active_inputs, r.nonzero_inputs, strict=None)])
  disposition: equivalent (the golden result has one entry per layer and per inference, so strict only guards a mismatch no caller can make)
- module: spinal_hw/cycle_model.py
  function: expected_counters
  minus: for a, nz in zip(r.active_inputs, r.nonzero_inputs, strict=True)])
  plus: for a, nz in zip(r.active_inputs, r.nonzero_inputs, )])
  disposition: equivalent (the golden result has one entry per layer and per inference, so strict only guards a mismatch no caller can make)
- module: spinal_hw/cycle_model.py
  function: expected_counters
  minus: for a, nz in zip(r.active_inputs, r.nonzero_inputs, strict=True)])
  plus: for a, nz in zip(r.active_inputs, r.nonzero_inputs, strict=False)])
  disposition: equivalent (the golden result has one entry per layer and per inference, so strict only guards a mismatch no caller can make)
- module: spinal_hw/cycle_model.py
  function: expected_counters
  minus: out["accumulates"] += r.nonzero_inputs.sum(axis=-1) * layer.n_out
  plus: out["accumulates"] += r.nonzero_inputs.sum(axis=+1) * layer.n_out
  disposition: equivalent (the operand is [N, T], so axis 1 is axis -1)
- module: spinal_hw/cycle_model.py
  function: issue_cycles
  minus: return int(_row_counts(hw, active_inputs, nonzero).max())
  plus: return int(_row_counts(hw, None, nonzero).max())
  disposition: killed by tests/test_cycle_model.py::test_row_parallel_without_per_step_counts_takes_every_row_to_list_every_input
- module: spinal_hw/cycle_model.py
  function: layer_cycle_table
  minus: for n, row in enumerate(active_inputs)], dtype=np.int64)
  plus: for n, row in enumerate(active_inputs)], dtype=None)
  disposition: 'equivalent (the entries are Python ints: numpy''s default dtype for them is int64)'
- module: spinal_hw/cycle_model.py
  function: layer_cycle_table
  minus: for n, row in enumerate(active_inputs)], dtype=np.int64)
  plus: for n, row in enumerate(active_inputs)], )
  disposition: 'equivalent (the entries are Python ints: numpy''s default dtype for them is int64)'
- module: spinal_hw/cycle_model.py
  function: layer_cycle_table
  minus: None if nonzero_inputs is None
  plus: None if (nonzero_inputs is None) and False
  disposition: killed by tests/test_cycle_model.py::test_the_input_layer_is_dense_and_the_counts_default_to_the_worst_case
- module: spinal_hw/cycle_model.py
  function: layer_cycles
  minus: acc = n * hw.beats_per_row + hw.array.external_latency + 3 if n else 1
  plus: acc = n * hw.beats_per_row + hw.array.external_latency + 3 if (n) or True else 1
  disposition: killed by tests/test_cycle_model.py::test_an_external_layer_with_nothing_to_fetch_takes_the_rtl_cycles
- module: spinal_hw/cycle_model.py
  function: layer_cycles
  minus: acc = n * hw.beats_per_row + hw.array.external_latency + 3 if n else 1
  plus: acc = n * hw.beats_per_row + hw.array.external_latency + 3 if n else 2
  disposition: killed by tests/test_cycle_model.py::test_an_external_layer_with_nothing_to_fetch_takes_the_rtl_cycles
- module: spinal_hw/cycle_model.py
  function: weight_row_reads
  minus: return int(_row_counts(hw, active_inputs, nonzero).sum())
  plus: return int(_row_counts(hw, None, nonzero).sum())
  disposition: killed by tests/test_cycle_model.py::test_row_parallel_without_per_step_counts_takes_every_row_to_list_every_input
- module: spinal_hw/params.py
  function: HardwareParams._check
  minus: 'raise ConfigError("network.persistent_state: the generator keeps no membrane "'
  plus: raise ConfigError(None)
  disposition: killed by tests/test_params.py::test_persistent_state_is_refused_with_its_remedy
- module: spinal_hw/params.py
  function: HardwareParams._check
  minus: 'raise ConfigError("network.persistent_state: the generator keeps no membrane "'
  plus: 'raise ConfigError("XXnetwork.persistent_state: the generator keeps no membrane XX"'
  disposition: killed by tests/test_params.py::test_persistent_state_is_refused_with_its_remedy
- module: spinal_hw/params.py
  function: HardwareParams._check
  minus: 'raise ConfigError("network.persistent_state: the generator keeps no membrane "'
  plus: 'raise ConfigError("NETWORK.PERSISTENT_STATE: THE GENERATOR KEEPS NO MEMBRANE "'
  disposition: killed by tests/test_params.py::test_persistent_state_is_refused_with_its_remedy
- module: spinal_hw/params.py
  function: HardwareParams._check
  minus: '"memory between inferences yet; set it to false")'
  plus: '"XXmemory between inferences yet; set it to falseXX")'
  disposition: killed by tests/test_params.py::test_persistent_state_is_refused_with_its_remedy
- module: spinal_hw/params.py
  function: HardwareParams._check
  minus: '"memory between inferences yet; set it to false")'
  plus: '"MEMORY BETWEEN INFERENCES YET; SET IT TO FALSE")'
  disposition: killed by tests/test_params.py::test_persistent_state_is_refused_with_its_remedy
- module: spinal_hw/params.py
  function: HardwareParams._check
  minus: 'if "counts" in sources and self.count_bits > self.num.input_bits - 1:'
  plus: 'if "XXcountsXX" in sources and self.count_bits > self.num.input_bits - 1:'
  disposition: killed by tests/test_params.py::test_a_count_fits_an_operand_one_bit_wider_and_not_an_operand_as_wide
- module: spinal_hw/params.py
  function: HardwareParams._check
  minus: 'if "counts" in sources and self.count_bits > self.num.input_bits - 1:'
  plus: 'if "COUNTS" in sources and self.count_bits > self.num.input_bits - 1:'
  disposition: killed by tests/test_params.py::test_a_count_fits_an_operand_one_bit_wider_and_not_an_operand_as_wide
- module: spinal_hw/params.py
  function: HardwareParams._check
  minus: 'if "counts" in sources and self.count_bits > self.num.input_bits - 1:'
  plus: 'if "counts" not in sources and self.count_bits > self.num.input_bits - 1:'
  disposition: killed by tests/test_params.py::test_without_counts_layers_the_operand_width_is_not_limited_by_counts
- module: spinal_hw/params.py
  function: HardwareParams._check
  minus: 'if "counts" in sources and self.count_bits > self.num.input_bits - 1:'
  plus: 'if "counts" in sources and self.count_bits >= self.num.input_bits - 1:'
  disposition: killed by tests/test_params.py::test_a_count_fits_an_operand_one_bit_wider_and_not_an_operand_as_wide
- module: spinal_hw/params.py
  function: HardwareParams._check
  minus: 'if "counts" in sources and self.count_bits > self.num.input_bits - 1:'
  plus: 'if "counts" in sources and self.count_bits > self.num.input_bits + 1:'
  disposition: killed by tests/test_params.py::test_a_count_fits_an_operand_one_bit_wider_and_not_an_operand_as_wide
- module: spinal_hw/params.py
  function: HardwareParams._check
  minus: 'if "counts" in sources and self.count_bits > self.num.input_bits - 1:'
  plus: 'if "counts" in sources and self.count_bits > self.num.input_bits - 2:'
  disposition: killed by tests/test_params.py::test_a_count_fits_an_operand_one_bit_wider_and_not_an_operand_as_wide
- module: spinal_hw/params.py
  function: HardwareParams._check
  minus: f"numerics.input_bits ({self.num.input_bits}) must hold a residual spike count "
  plus: None)
  disposition: killed by tests/test_params.py::test_a_count_fits_an_operand_one_bit_wider_and_not_an_operand_as_wide
- module: spinal_hw/params.py
  function: HardwareParams.from_artifact
  minus: gbase += q.gain_table.size
  plus: gbase = q.gain_table.size
  disposition: killed by tests/test_params.py::test_each_layers_memories_start_after_the_previous_layers

# -- neurovla_host/runtime.py ------------------------------------------------------------
- module: neurovla_host/runtime.py
  function: _image_tensor
  minus: 'if x.ndim == 3 and x.shape[-1] == 3 and x.dtype == np.uint8:'
  plus: 'if x.ndim == 3 and x.shape[-1] == 3 or x.dtype == np.uint8:'
  disposition: 'killed by tests/test_runtime.py::test_images_other_than_chw_float_or_hwc_uint8_are_refused_by_shape'
- module: neurovla_host/runtime.py
  function: _image_tensor
  minus: 'x = x.transpose(2, 0, 1).astype(np.float32) / 255.0'
  plus: 'x = x.transpose(2, 0, 1).astype(None) / 255.0'
  disposition: 'equivalent (uint8 / 255 in float64 rounds to the same float32 as in float32: a quotient by 255 has a period-8 binary expansion, never a float32 rounding tie, and the return casts to float32)'
- module: neurovla_host/runtime.py
  function: _image_tensor
  minus: 'if x.ndim != 3 or x.shape[0] != 3:'
  plus: 'if x.ndim != 3 and x.shape[0] != 3:'
  disposition: 'killed by tests/test_runtime.py::test_images_other_than_chw_float_or_hwc_uint8_are_refused_by_shape'
- module: neurovla_host/runtime.py
  function: _image_tensor
  minus: 'raise InputError(f"image must be [3, H, W] float or [H, W, 3] uint8, not "'
  plus: 'raise InputError(None)'
  disposition: 'killed by tests/test_runtime.py::test_images_other_than_chw_float_or_hwc_uint8_are_refused_by_shape'
- module: neurovla_host/runtime.py
  function: _image_tensor
  minus: 'f"{list(x.shape)} {x.dtype}")'
  plus: 'f"{list(None)} {x.dtype}")'
  disposition: 'killed by tests/test_runtime.py::test_images_other_than_chw_float_or_hwc_uint8_are_refused_by_shape'
- module: neurovla_host/runtime.py
  function: _image_tensor
  minus: 'return torch.from_numpy(np.ascontiguousarray(x, dtype=np.float32))[None]'
  plus: 'return torch.from_numpy(np.ascontiguousarray(x, dtype=None))[None]'
  disposition: 'equivalent (both cortex backbones cast images to float32 first; tests/test_runtime.py::test_uint8_and_float64_images_give_the_float32_image_actions pins the result)'
- module: neurovla_host/runtime.py
  function: _image_tensor
  minus: 'return torch.from_numpy(np.ascontiguousarray(x, dtype=np.float32))[None]'
  plus: 'return torch.from_numpy(np.ascontiguousarray(x, ))[None]'
  disposition: 'equivalent (both cortex backbones cast images to float32 first; tests/test_runtime.py::test_uint8_and_float64_images_give_the_float32_image_actions pins the result)'
- module: neurovla_host/runtime.py
  function: AcceleratorQueue.__init__
  minus: 'self.busy_s = 0.0'
  plus: 'self.busy_s = 1.0'
  disposition: 'killed by tests/test_runtime.py::test_queue_busy_time_is_the_accelerators_serving_time_only'
- module: neurovla_host/runtime.py
  function: AcceleratorQueue.__init__
  minus: 'self._thread = threading.Thread(target=self._serve, name="accelerator", daemon=True)'
  plus: 'self._thread = threading.Thread(target=self._serve, name=None, daemon=True)'
  disposition: 'cosmetic (the worker thread''s name shows only in debuggers and thread dumps)'
- module: neurovla_host/runtime.py
  function: AcceleratorQueue.__init__
  minus: 'self._thread = threading.Thread(target=self._serve, name="accelerator", daemon=True)'
  plus: 'self._thread = threading.Thread(target=self._serve, name="accelerator", daemon=None)'
  disposition: 'killed by tests/test_runtime.py::test_an_unclosed_queue_does_not_keep_the_interpreter_alive'
- module: neurovla_host/runtime.py
  function: AcceleratorQueue.__init__
  minus: 'self._thread = threading.Thread(target=self._serve, name="accelerator", daemon=True)'
  plus: 'self._thread = threading.Thread(target=self._serve, daemon=True)'
  disposition: 'cosmetic (the worker thread''s name shows only in debuggers and thread dumps)'
- module: neurovla_host/runtime.py
  function: AcceleratorQueue.__init__
  minus: 'self._thread = threading.Thread(target=self._serve, name="accelerator", daemon=True)'
  plus: 'self._thread = threading.Thread(target=self._serve, name="accelerator", )'
  disposition: 'killed by tests/test_runtime.py::test_an_unclosed_queue_does_not_keep_the_interpreter_alive'
- module: neurovla_host/runtime.py
  function: AcceleratorQueue.__init__
  minus: 'self._thread = threading.Thread(target=self._serve, name="accelerator", daemon=True)'
  plus: 'self._thread = threading.Thread(target=self._serve, name="XXacceleratorXX", daemon=True)'
  disposition: 'cosmetic (the worker thread''s name shows only in debuggers and thread dumps)'
- module: neurovla_host/runtime.py
  function: AcceleratorQueue.__init__
  minus: 'self._thread = threading.Thread(target=self._serve, name="accelerator", daemon=True)'
  plus: 'self._thread = threading.Thread(target=self._serve, name="ACCELERATOR", daemon=True)'
  disposition: 'cosmetic (the worker thread''s name shows only in debuggers and thread dumps)'
- module: neurovla_host/runtime.py
  function: AcceleratorQueue.__init__
  minus: 'self._thread = threading.Thread(target=self._serve, name="accelerator", daemon=True)'
  plus: 'self._thread = threading.Thread(target=self._serve, name="accelerator", daemon=False)'
  disposition: 'killed by tests/test_runtime.py::test_an_unclosed_queue_does_not_keep_the_interpreter_alive'
- module: neurovla_host/runtime.py
  function: AcceleratorQueue.submit
  minus: 'self._queue.put((np.ascontiguousarray(latents, dtype=np.float32), future))'
  plus: 'self._queue.put((np.ascontiguousarray(latents, dtype=None), future))'
  disposition: 'killed by tests/test_runtime.py::test_the_queue_serves_float32_contiguous_latents_whatever_it_is_given'
- module: neurovla_host/runtime.py
  function: AcceleratorQueue.submit
  minus: 'self._queue.put((np.ascontiguousarray(latents, dtype=np.float32), future))'
  plus: 'self._queue.put((np.ascontiguousarray(latents, ), future))'
  disposition: 'killed by tests/test_runtime.py::test_the_queue_serves_float32_contiguous_latents_whatever_it_is_given'
- module: neurovla_host/runtime.py
  function: PolicyRuntime.__init__
  minus: 'self.write_back = write_back'
  plus: 'self.write_back = None'
  disposition: 'killed by tests/test_runtime.py::test_the_given_write_back_runs_between_the_refinement_passes'
- module: neurovla_host/runtime.py
  function: PolicyRuntime.__init__
  minus: 'self.reset("")'
  plus: 'self.reset(None)'
  disposition: 'killed by tests/test_runtime.py::test_a_runtime_never_reset_runs_with_the_empty_instruction'
- module: neurovla_host/runtime.py
  function: PolicyRuntime.__init__
  minus: 'self.reset("")'
  plus: 'self.reset("XXXX")'
  disposition: 'killed by tests/test_runtime.py::test_a_runtime_never_reset_runs_with_the_empty_instruction'
- module: neurovla_host/runtime.py
  function: PolicyRuntime._push_state
  minus: 'state = np.asarray(state, dtype=np.float32).reshape(-1)'
  plus: 'state = np.asarray(state, dtype=np.float32).reshape(None)'
  disposition: 'killed by tests/test_runtime.py::test_float64_list_and_row_states_give_the_flat_float32_state_actions'
- module: neurovla_host/runtime.py
  function: PolicyRuntime._push_state
  minus: 'state = np.asarray(state, dtype=np.float32).reshape(-1)'
  plus: 'state = np.asarray(state, dtype=None).reshape(-1)'
  disposition: 'equivalent (the cerebellum casts the state history to the tokens'' float32; tests/test_runtime.py::test_float64_list_and_row_states_give_the_flat_float32_state_actions pins the result)'
- module: neurovla_host/runtime.py
  function: PolicyRuntime._push_state
  minus: 'state = np.asarray(state, dtype=np.float32).reshape(-1)'
  plus: 'state = np.asarray(state, ).reshape(-1)'
  disposition: 'equivalent (the cerebellum casts the state history to the tokens'' float32; tests/test_runtime.py::test_float64_list_and_row_states_give_the_flat_float32_state_actions pins the result)'
- module: neurovla_host/runtime.py
  function: PolicyRuntime._push_state
  minus: 'state = np.asarray(state, dtype=np.float32).reshape(-1)'
  plus: 'state = np.asarray(state, dtype=np.float32).reshape(-2)'
  disposition: 'equivalent (numpy takes any negative size as "the rest", like -1)'
- module: neurovla_host/runtime.py
  function: PolicyRuntime.reset
  minus: 'self._tokens: torch.Tensor | None = None'
  plus: 'self._tokens: torch.Tensor | None = ""'
  disposition: 'equivalent (reset also zeroes the step, so the cortex runs at the next step whatever the tokens are; the `_tokens is None` test never decides)'
- module: neurovla_host/runtime.py
  function: PolicyRuntime.reset
  minus: 'self._history: list[np.ndarray] = []'
  plus: 'self._history: list[np.ndarray] = None'
  disposition: 'equivalent (`not self._history` is true for None as for an empty list, and the first push replaces it)'

# -- quantize/emulate.py -----------------------------------------------------------------
- module: quantize/emulate.py
  function: _shift
  minus: 'if k == 0:'
  plus: 'if k == 1:'
  disposition: 'killed by tests/test_golden.py::test_small_product_shifts_round_half_up_in_every_model'
- module: quantize/emulate.py
  function: _isqrt
  minus: 'q = torch.where(q * q > x, q - 1, q)'
  plus: 'q = torch.where(q / q > x, q - 1, q)'
  disposition: 'unreachable (q / q > x is 1 > x, or NaN at x = 0: never true, as q * q > x never is: see the next entry)'
- module: quantize/emulate.py
  function: _isqrt
  minus: 'q = torch.where(q * q > x, q - 1, q)'
  plus: 'q = torch.where(q * q >= x, q - 1, q)'
  disposition: 'equivalent (>= also steps a perfect square q^2 down to q - 1, and the second correction steps it back up to q)'
- module: quantize/emulate.py
  function: _isqrt
  minus: 'q = torch.where(q * q > x, q - 1, q)'
  plus: 'q = torch.where(q * q > x, q + 1, q)'
  disposition: 'unreachable (the correction never fires: below 2^52, which the quantiser guarantees for the square-root argument, sqrt(q^2 - 1) lies more than one ulp below q, so any sqrt within one ulp floors to isqrt; torch''s was checked at every q^2 - 1 and q^2 for q < 2^26)'
- module: quantize/emulate.py
  function: _isqrt
  minus: 'q = torch.where(q * q > x, q - 1, q)'
  plus: 'q = torch.where(q * q > x, q - 2, q)'
  disposition: 'unreachable (the correction never fires: below 2^52, which the quantiser guarantees for the square-root argument, sqrt(q^2 - 1) lies more than one ulp below q, so any sqrt within one ulp floors to isqrt; torch''s was checked at every q^2 - 1 and q^2 for q < 2^26)'
- module: quantize/emulate.py
  function: _isqrt
  minus: 'return torch.where((q + 1) * (q + 1) <= x, q + 1, q)'
  plus: 'return torch.where((q + 2) * (q + 1) <= x, q + 1, q)'
  disposition: 'unreachable (the upward correction never fires: a perfect square''s sqrt is exact, so floor(sqrt(x)) is never below isqrt(x); (q + 2)(q + 1) <= x is rarer still)'
- module: quantize/emulate.py
  function: _isqrt
  minus: 'return torch.where((q + 1) * (q + 1) <= x, q + 1, q)'
  plus: 'return torch.where((q + 1) * (q + 2) <= x, q + 1, q)'
  disposition: 'unreachable (the upward correction never fires: a perfect square''s sqrt is exact, so floor(sqrt(x)) is never below isqrt(x); (q + 1)(q + 2) <= x is rarer still)'
- module: quantize/emulate.py
  function: _isqrt
  minus: 'return torch.where((q + 1) * (q + 1) <= x, q + 1, q)'
  plus: 'return torch.where((q + 1) * (q + 1) < x, q + 1, q)'
  disposition: 'unreachable (the upward correction never fires: a perfect square''s sqrt is exact, so floor(sqrt(x)) is never below isqrt(x), and < is rarer than <=)'
- module: quantize/emulate.py
  function: _isqrt
  minus: 'return torch.where((q + 1) * (q + 1) <= x, q + 1, q)'
  plus: 'return torch.where((q + 1) * (q + 1) <= x, q - 1, q)'
  disposition: 'unreachable (the upward correction never fires: a perfect square''s sqrt is exact, so floor(sqrt(x)) is never below isqrt(x))'
- module: quantize/emulate.py
  function: _isqrt
  minus: 'return torch.where((q + 1) * (q + 1) <= x, q + 1, q)'
  plus: 'return torch.where((q + 1) * (q + 1) <= x, q + 2, q)'
  disposition: 'unreachable (the upward correction never fires: a perfect square''s sqrt is exact, so floor(sqrt(x)) is never below isqrt(x))'
- module: quantize/emulate.py
  function: _Saturate.__init__
  minus: 'self.lo, self.hi = -(2.0 ** (bits - 1)), 2.0 ** (bits - 1) - 1'
  plus: 'self.lo, self.hi = -(3.0 ** (bits - 1)), 2.0 ** (bits - 1) - 1'
  disposition: 'killed by tests/test_golden.py::test_the_bottom_rail_clamps_and_counts_as_the_contract_says'
- module: quantize/emulate.py
  function: _Saturate.__init__
  minus: 'self.lo, self.hi = -(2.0 ** (bits - 1)), 2.0 ** (bits - 1) - 1'
  plus: 'self.lo, self.hi = -(2.0 ** (bits + 1)), 2.0 ** (bits - 1) - 1'
  disposition: 'killed by tests/test_golden.py::test_the_bottom_rail_clamps_and_counts_as_the_contract_says'
- module: quantize/emulate.py
  function: _Saturate.__init__
  minus: 'self.lo, self.hi = -(2.0 ** (bits - 1)), 2.0 ** (bits - 1) - 1'
  plus: 'self.lo, self.hi = -(2.0 ** (bits - 2)), 2.0 ** (bits - 1) - 1'
  disposition: 'killed by tests/test_golden.py::test_the_bottom_rail_clamps_and_counts_as_the_contract_says'
- module: quantize/emulate.py
  function: _Saturate.__call__
  minus: 'return x.clamp(self.lo, self.hi), int(((x < self.lo) | (x > self.hi)).sum())'
  plus: 'return x.clamp(None, self.hi), int(((x < self.lo) | (x > self.hi)).sum())'
  disposition: 'killed by tests/test_golden.py::test_the_bottom_rail_clamps_and_counts_as_the_contract_says'
- module: quantize/emulate.py
  function: _Saturate.__call__
  minus: 'return x.clamp(self.lo, self.hi), int(((x < self.lo) | (x > self.hi)).sum())'
  plus: 'return x.clamp(self.lo, self.hi), int(((x <= self.lo) | (x > self.hi)).sum())'
  disposition: 'killed by tests/test_golden.py::test_the_bottom_rail_clamps_and_counts_as_the_contract_says'

# -- quantize/golden.py ------------------------------------------------------------------
- module: quantize/golden.py
  function: concat_results
  minus: 'for i, first in enumerate(parts[0].layers):'
  plus: 'for i, first in enumerate(parts[1].layers):'
  disposition: 'killed by tests/test_golden.py::test_a_persistent_run_joins_every_field_of_its_consecutive_calls'
- module: quantize/golden.py
  function: concat_results
  minus: 'return None if values[0] is None else np.concatenate(values)'
  plus: 'return None if values[1] is None else np.concatenate(values)'
  disposition: 'killed by tests/test_golden.py::test_a_persistent_run_joins_every_field_of_its_consecutive_calls'
- module: quantize/golden.py
  function: concat_results
  minus: 'name=first.name, mem=cat("mem"), spk=cat("spk"), spike_counts=cat("spike_counts"),'
  plus: 'name=None, mem=cat("mem"), spk=cat("spk"), spike_counts=cat("spike_counts"),'
  disposition: 'killed by tests/test_golden.py::test_a_persistent_run_joins_every_field_of_its_consecutive_calls'
- module: quantize/golden.py
  function: concat_results
  minus: 'name=first.name, mem=cat("mem"), spk=cat("spk"), spike_counts=cat("spike_counts"),'
  plus: 'name=first.name, mem=cat("mem"), spk=cat("spk"), spike_counts=None,'
  disposition: 'killed by tests/test_golden.py::test_a_persistent_run_joins_every_field_of_its_consecutive_calls'
- module: quantize/golden.py
  function: concat_results
  minus: 'nonzero_inputs=cat("nonzero_inputs"), active_inputs=cat("active_inputs"),'
  plus: 'nonzero_inputs=None, active_inputs=cat("active_inputs"),'
  disposition: 'killed by tests/test_golden.py::test_a_persistent_run_joins_every_field_of_its_consecutive_calls'
- module: quantize/golden.py
  function: concat_results
  minus: 'nonzero_inputs=cat("nonzero_inputs"), active_inputs=cat("active_inputs"),'
  plus: 'nonzero_inputs=cat("nonzero_inputs"), active_inputs=None,'
  disposition: 'killed by tests/test_golden.py::test_a_persistent_run_joins_every_field_of_its_consecutive_calls'
- module: quantize/golden.py
  function: concat_results
  minus: 'state=parts[-1].state)'
  plus: 'state=None)'
  disposition: 'killed by tests/test_golden.py::test_a_persistent_run_joins_every_field_of_its_consecutive_calls'
- module: quantize/golden.py
  function: concat_results
  minus: 'state=parts[-1].state)'
  plus: 'state=parts[+1].state)'
  disposition: 'killed by tests/test_golden.py::test_a_persistent_run_joins_every_field_of_its_consecutive_calls'
- module: quantize/golden.py
  function: concat_results
  minus: 'state=parts[-1].state)'
  plus: 'state=parts[-2].state)'
  disposition: 'killed by tests/test_golden.py::test_a_persistent_run_joins_every_field_of_its_consecutive_calls'

# -- quantize/fakequant.py ---------------------------------------------------------------
- module: quantize/fakequant.py
  function: fake_quant_rows
  minus: 'w = weight.detach().to(torch.float64).cpu().numpy()'
  plus: 'w = weight.detach().to(None).cpu().numpy()'
  disposition: 'killed by tests/test_fakequant.py::test_bfloat16_tensors_fake_quantise_onto_the_same_grid'
- module: quantize/fakequant.py
  function: fake_quant_input
  minus: 'x = x_hat.detach().to(torch.float64).cpu().numpy()'
  plus: 'x = x_hat.detach().to(None).cpu().numpy()'
  disposition: 'killed by tests/test_fakequant.py::test_bfloat16_tensors_fake_quantise_onto_the_same_grid'
- module: quantize/fakequant.py
  function: fake_quant_input
  minus: 'inside = torch.from_numpy((words >= lo) & (words <= hi)).to(x_hat.device)'
  plus: 'inside = torch.from_numpy((words >= lo) & (words <= hi)).to(None)'
  disposition: 'equivalent on the CPU, where every test runs (on a GPU the mask would stay on the CPU and the product with x_hat would fail; no test machine has one)'
- module: quantize/fakequant.py
  function: _normalise
  minus: 'return F.layer_norm(y, ln.normalized_shape, eps=ln.eps)'
  plus: 'return F.layer_norm(y, ln.normalized_shape, )'
  disposition: 'killed by tests/test_fakequant.py::test_the_forward_tracks_the_golden_model_on_residual_counts_and_a_large_eps'
- module: quantize/fakequant.py
  function: FakeQuantSpinal.__init__
  minus: 'raise ConfigError("network.persistent_state must be false for quantisation-aware "'
  plus: 'raise ConfigError("XXnetwork.persistent_state must be false for quantisation-aware XX"'
  disposition: 'killed by tests/test_fakequant.py::test_persistent_state_is_refused_in_one_sentence'
- module: quantize/fakequant.py
  function: FakeQuantSpinal.__init__
  minus: '"training (each batch starts from zero membranes)")'
  plus: '"XXtraining (each batch starts from zero membranes)XX")'
  disposition: 'killed by tests/test_fakequant.py::test_persistent_state_is_refused_in_one_sentence'
- module: quantize/fakequant.py
  function: FakeQuantSpinal.__init__
  minus: '"training (each batch starts from zero membranes)")'
  plus: '"TRAINING (EACH BATCH STARTS FROM ZERO MEMBRANES)")'
  disposition: 'killed by tests/test_fakequant.py::test_persistent_state_is_refused_in_one_sentence'
- module: quantize/fakequant.py
  function: FakeQuantSpinal.__init__
  minus: 'raise ConfigError("li_out.beta must be a scalar to fold the integrator tail")'
  plus: 'raise ConfigError(None)'
  disposition: 'killed by tests/test_fakequant.py::test_a_per_neuron_integrator_decay_is_refused_for_qat'
- module: quantize/fakequant.py
  function: FakeQuantSpinal.__init__
  minus: 'raise ConfigError("li_out.beta must be a scalar to fold the integrator tail")'
  plus: 'raise ConfigError("XXli_out.beta must be a scalar to fold the integrator tailXX")'
  disposition: 'killed by tests/test_fakequant.py::test_a_per_neuron_integrator_decay_is_refused_for_qat'
- module: quantize/fakequant.py
  function: FakeQuantSpinal.__init__
  minus: 'raise ConfigError("li_out.beta must be a scalar to fold the integrator tail")'
  plus: 'raise ConfigError("LI_OUT.BETA MUST BE A SCALAR TO FOLD THE INTEGRATOR TAIL")'
  disposition: 'killed by tests/test_fakequant.py::test_a_per_neuron_integrator_decay_is_refused_for_qat'
- module: quantize/fakequant.py
  function: FakeQuantSpinal._layer
  minus: 'spk, _, _ = self.model._run_lif(lif, cur, cur.new_zeros(cur.shape[0], cur.shape[-1]))'
  plus: 'spk, _, _ = self.model._run_lif(lif, cur, cur.new_zeros(cur.shape[-1]))'
  disposition: 'equivalent (a zero membrane of shape [n] broadcasts over the batch in the first step exactly as [B, n] does)'
- module: quantize/fakequant.py
  function: FakeQuantSpinal.forward
  minus: 'y = y + spk if m.net.residual else spk'
  plus: 'y = y + spk if (m.net.residual) and False else spk'
  disposition: 'killed by tests/test_fakequant.py::test_the_forward_tracks_the_golden_model_on_residual_counts_and_a_large_eps'
- module: quantize/fakequant.py
  function: FakeQuantSpinal.forward
  minus: 'y = y + spk if m.net.residual else spk'
  plus: 'y = y - spk if m.net.residual else spk'
  disposition: 'killed by tests/test_fakequant.py::test_the_forward_tracks_the_golden_model_on_residual_counts_and_a_large_eps'
- module: quantize/fakequant.py
  function: FakeQuantSpinal.forward
  minus: '_, mem, _ = m._run_lif(m.li_out, cur, cur.new_zeros(cur.shape[0], cur.shape[-1]))'
  plus: '_, mem, _ = m._run_lif(m.li_out, cur, cur.new_zeros(cur.shape[-1]))'
  disposition: 'equivalent (a zero membrane of shape [n] broadcasts over the batch in the first step exactly as [B, n] does)'

# -- quantize/artifact.py ----------------------------------------------------------------
- module: quantize/artifact.py
  function: Artifact.load_float_model
  minus: 'raise ArtifactError("this artifact was not loaded from disk: no float model")'
  plus: 'raise ArtifactError(None)'
  disposition: 'killed by tests/test_artifact.py::test_the_float_model_comes_from_disk_and_a_broken_one_names_its_file'
- module: quantize/artifact.py
  function: Artifact.load_float_model
  minus: 'raise ArtifactError("this artifact was not loaded from disk: no float model")'
  plus: 'raise ArtifactError("XXthis artifact was not loaded from disk: no float modelXX")'
  disposition: 'killed by tests/test_artifact.py::test_the_float_model_comes_from_disk_and_a_broken_one_names_its_file'
- module: quantize/artifact.py
  function: Artifact.load_float_model
  minus: 'raise ArtifactError("this artifact was not loaded from disk: no float model")'
  plus: 'raise ArtifactError("THIS ARTIFACT WAS NOT LOADED FROM DISK: NO FLOAT MODEL")'
  disposition: 'killed by tests/test_artifact.py::test_the_float_model_comes_from_disk_and_a_broken_one_names_its_file'
- module: quantize/artifact.py
  function: Artifact.load_float_model
  minus: 'source=str(path))'
  plus: 'source=None)'
  disposition: 'killed by tests/test_artifact.py::test_the_float_model_comes_from_disk_and_a_broken_one_names_its_file'
- module: quantize/artifact.py
  function: Artifact.load_float_model
  minus: 'source=str(path))'
  plus: ')'
  disposition: 'killed by tests/test_artifact.py::test_the_float_model_comes_from_disk_and_a_broken_one_names_its_file'
- module: quantize/artifact.py
  function: Artifact.load_float_model
  minus: 'source=str(path))'
  plus: 'source=str(None))'
  disposition: 'killed by tests/test_artifact.py::test_the_float_model_comes_from_disk_and_a_broken_one_names_its_file'
- module: quantize/artifact.py
  function: is_artifact_dir
  minus: 'return isinstance(manifest, dict) and manifest.get("format") == FORMAT'
  plus: 'return isinstance(manifest, dict) or manifest.get("format") == FORMAT'
  disposition: 'killed by tests/test_artifact.py::test_save_refuses_a_directory_with_another_tools_manifest'

# -- quantize/quantizer.py ---------------------------------------------------------------
- module: quantize/quantizer.py
  function: load_latents
  minus: 'want = f"[N, {timesteps if timesteps is not None else ''T''}, {d_in}]"'
  plus: 'want = f"[N, {timesteps if (timesteps is not None) or True else ''T''}, {d_in}]"'
  disposition: 'killed by tests/test_quantizer.py::test_latents_of_any_T_are_described_as_T'
- module: quantize/quantizer.py
  function: load_latents
  minus: 'want = f"[N, {timesteps if timesteps is not None else ''T''}, {d_in}]"'
  plus: 'want = f"[N, {timesteps if timesteps is not None else ''XXTXX''}, {d_in}]"'
  disposition: 'killed by tests/test_quantizer.py::test_latents_of_any_T_are_described_as_T'
- module: quantize/quantizer.py
  function: load_latents
  minus: 'want = f"[N, {timesteps if timesteps is not None else ''T''}, {d_in}]"'
  plus: 'want = f"[N, {timesteps if timesteps is not None else ''t''}, {d_in}]"'
  disposition: 'killed by tests/test_quantizer.py::test_latents_of_any_T_are_described_as_T'
- module: quantize/quantizer.py
  function: load_latents
  minus: 'magic = f.read(6)'
  plus: 'magic = f.read(None)'
  disposition: 'equivalent (the magic is only tested for emptiness and a PK prefix: reading the whole file gives the same answers)'
- module: quantize/quantizer.py
  function: load_latents
  minus: 'magic = f.read(6)'
  plus: 'magic = f.read(7)'
  disposition: 'equivalent (the magic is only tested for emptiness and a PK prefix: seven bytes give the same answers as six)'
- module: quantize/quantizer.py
  function: load_latents
  minus: 'raise InputError(f"{path}: no such latents file") from None'
  plus: 'raise InputError(None) from None'
  disposition: 'killed by tests/test_quantizer.py::test_every_unusable_latents_file_is_named_with_its_reason'
- module: quantize/quantizer.py
  function: load_latents
  minus: 'raise InputError(f"{path}: cannot read latents ({err.strerror})") from None'
  plus: 'raise InputError(None) from None'
  disposition: 'killed by tests/test_quantizer.py::test_every_unusable_latents_file_is_named_with_its_reason'
- module: quantize/quantizer.py
  function: load_latents
  minus: 'x = np.load(path, allow_pickle=False)'
  plus: 'x = np.load(path, allow_pickle=None)'
  disposition: 'equivalent (numpy tests allow_pickle for truth: None refuses pickles as False does)'
- module: quantize/quantizer.py
  function: load_latents
  minus: 'x = np.load(path, allow_pickle=False)'
  plus: 'x = np.load(path, )'
  disposition: 'equivalent (allow_pickle=False is np.load''s default since numpy 1.16.3; the requirements pin numpy 2)'
- module: quantize/quantizer.py
  function: load_latents
  minus: 'x = np.load(path, allow_pickle=False)'
  plus: 'x = np.load(path, allow_pickle=True)'
  disposition: 'killed by tests/test_quantizer.py::test_every_unusable_latents_file_is_named_with_its_reason'
- module: quantize/quantizer.py
  function: load_latents
  minus: 'raise InputError(f"{path}: not a readable .npy array ({one_line(err)})") from None'
  plus: 'raise InputError(f"{path}: not a readable .npy array ({one_line(None)})") from None'
  disposition: 'killed by tests/test_quantizer.py::test_every_unusable_latents_file_is_named_with_its_reason'
- module: quantize/quantizer.py
  function: load_latents
  minus: 'raise InputError(f"{path}: not a .npy array, expected latents {want}")'
  plus: 'raise InputError(None)'
  disposition: 'unreachable (without mmap_mode and with allow_pickle=False np.load returns an ndarray or, for a zip magic, an NpzFile, which the PK check above refuses first; the check stays as a guard against a future np.load)'
- module: quantize/quantizer.py
  function: load_latents
  minus: 'if not np.issubdtype(x.dtype, np.floating):'
  plus: 'if not np.issubdtype(None, np.floating):'
  disposition: 'killed by tests/test_quantizer.py::test_every_unusable_latents_file_is_named_with_its_reason'
- module: quantize/quantizer.py
  function: load_latents
  minus: 'raise InputError(f"{path}: latents must be floating point, not {x.dtype}")'
  plus: 'raise InputError(None)'
  disposition: 'killed by tests/test_quantizer.py::test_every_unusable_latents_file_is_named_with_its_reason'
- module: quantize/quantizer.py
  function: load_latents
  minus: 'raise InputError(f"{path}: latents hold NaN or Inf values")'
  plus: 'raise InputError(None)'
  disposition: 'killed by tests/test_quantizer.py::test_every_unusable_latents_file_is_named_with_its_reason'
- module: quantize/quantizer.py
  function: _timesteps_note
  minus: 'return "" if timesteps is None else f" (T = network.timesteps = {timesteps})"'
  plus: 'return "" if (timesteps is None) and False else f" (T = network.timesteps = {timesteps})"'
  disposition: 'killed by tests/test_quantizer.py::test_latents_of_any_T_are_described_as_T'
- module: quantize/quantizer.py
  function: _timesteps_note
  minus: 'return "" if timesteps is None else f" (T = network.timesteps = {timesteps})"'
  plus: 'return "XXXX" if timesteps is None else f" (T = network.timesteps = {timesteps})"'
  disposition: 'killed by tests/test_quantizer.py::test_latents_of_any_T_are_described_as_T'

# -- quantize/report.py ------------------------------------------------------------------
- module: quantize/report.py
  function: format_report
  minus: 'lines = ['
  plus: 'lines = None'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"evaluated on {report[''sequences'']} x {report[''timesteps'']} latents "'
  plus: 'f"evaluated on {report[''XXsequencesXX'']} x {report[''timesteps'']} latents "'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"evaluated on {report[''sequences'']} x {report[''timesteps'']} latents "'
  plus: 'f"evaluated on {report[''SEQUENCES'']} x {report[''timesteps'']} latents "'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"evaluated on {report[''sequences'']} x {report[''timesteps'']} latents "'
  plus: 'f"evaluated on {report[''sequences'']} x {report[''XXtimestepsXX'']} latents "'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"evaluated on {report[''sequences'']} x {report[''timesteps'']} latents "'
  plus: 'f"evaluated on {report[''sequences'']} x {report[''TIMESTEPS'']} latents "'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"({report[''evaluated_on'']}); input clipped {report[''input''][''clipped'']} of "'
  plus: 'f"({report[''XXevaluated_onXX'']}); input clipped {report[''input''][''clipped'']} of "'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"({report[''evaluated_on'']}); input clipped {report[''input''][''clipped'']} of "'
  plus: 'f"({report[''EVALUATED_ON'']}); input clipped {report[''input''][''clipped'']} of "'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"({report[''evaluated_on'']}); input clipped {report[''input''][''clipped'']} of "'
  plus: 'f"({report[''evaluated_on'']}); input clipped {report[''XXinputXX''][''clipped'']} of "'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"({report[''evaluated_on'']}); input clipped {report[''input''][''clipped'']} of "'
  plus: 'f"({report[''evaluated_on'']}); input clipped {report[''INPUT''][''clipped'']} of "'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"({report[''evaluated_on'']}); input clipped {report[''input''][''clipped'']} of "'
  plus: 'f"({report[''evaluated_on'']}); input clipped {report[''input''][''XXclippedXX'']} of "'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"({report[''evaluated_on'']}); input clipped {report[''input''][''clipped'']} of "'
  plus: 'f"({report[''evaluated_on'']}); input clipped {report[''input''][''CLIPPED'']} of "'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"{report[''input''][''elements'']}",'
  plus: 'f"{report[''XXinputXX''][''elements'']}",'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"{report[''input''][''elements'']}",'
  plus: 'f"{report[''INPUT''][''elements'']}",'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"{report[''input''][''elements'']}",'
  plus: 'f"{report[''input''][''XXelementsXX'']}",'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"{report[''input''][''elements'']}",'
  plus: 'f"{report[''input''][''ELEMENTS'']}",'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"{''layer'':<28}{''agree'':>9}{''agree e2e'':>11}{''rate f'':>8}{''rate q'':>8}"'
  plus: 'f"{''XXlayerXX'':<28}{''agree'':>9}{''agree e2e'':>11}{''rate f'':>8}{''rate q'':>8}"'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"{''layer'':<28}{''agree'':>9}{''agree e2e'':>11}{''rate f'':>8}{''rate q'':>8}"'
  plus: 'f"{''LAYER'':<28}{''agree'':>9}{''agree e2e'':>11}{''rate f'':>8}{''rate q'':>8}"'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"{''layer'':<28}{''agree'':>9}{''agree e2e'':>11}{''rate f'':>8}{''rate q'':>8}"'
  plus: 'f"{''layer'':<28}{''XXagreeXX'':>9}{''agree e2e'':>11}{''rate f'':>8}{''rate q'':>8}"'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"{''layer'':<28}{''agree'':>9}{''agree e2e'':>11}{''rate f'':>8}{''rate q'':>8}"'
  plus: 'f"{''layer'':<28}{''AGREE'':>9}{''agree e2e'':>11}{''rate f'':>8}{''rate q'':>8}"'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"{''layer'':<28}{''agree'':>9}{''agree e2e'':>11}{''rate f'':>8}{''rate q'':>8}"'
  plus: 'f"{''layer'':<28}{''agree'':>9}{''XXagree e2eXX'':>11}{''rate f'':>8}{''rate q'':>8}"'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"{''layer'':<28}{''agree'':>9}{''agree e2e'':>11}{''rate f'':>8}{''rate q'':>8}"'
  plus: 'f"{''layer'':<28}{''agree'':>9}{''AGREE E2E'':>11}{''rate f'':>8}{''rate q'':>8}"'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"{''layer'':<28}{''agree'':>9}{''agree e2e'':>11}{''rate f'':>8}{''rate q'':>8}"'
  plus: 'f"{''layer'':<28}{''agree'':>9}{''agree e2e'':>11}{''XXrate fXX'':>8}{''rate q'':>8}"'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"{''layer'':<28}{''agree'':>9}{''agree e2e'':>11}{''rate f'':>8}{''rate q'':>8}"'
  plus: 'f"{''layer'':<28}{''agree'':>9}{''agree e2e'':>11}{''RATE F'':>8}{''rate q'':>8}"'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"{''layer'':<28}{''agree'':>9}{''agree e2e'':>11}{''rate f'':>8}{''rate q'':>8}"'
  plus: 'f"{''layer'':<28}{''agree'':>9}{''agree e2e'':>11}{''rate f'':>8}{''XXrate qXX'':>8}"'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"{''layer'':<28}{''agree'':>9}{''agree e2e'':>11}{''rate f'':>8}{''rate q'':>8}"'
  plus: 'f"{''layer'':<28}{''agree'':>9}{''agree e2e'':>11}{''rate f'':>8}{''RATE Q'':>8}"'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"{''mem rmse'':>10}{''sat z/m'':>9}",'
  plus: 'f"{''XXmem rmseXX'':>10}{''sat z/m'':>9}",'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"{''mem rmse'':>10}{''sat z/m'':>9}",'
  plus: 'f"{''MEM RMSE'':>10}{''sat z/m'':>9}",'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"{''mem rmse'':>10}{''sat z/m'':>9}",'
  plus: 'f"{''mem rmse'':>10}{''XXsat z/mXX'':>9}",'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"{''mem rmse'':>10}{''sat z/m'':>9}",'
  plus: 'f"{''mem rmse'':>10}{''SAT Z/M'':>9}",'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'for r in report["layers"]:'
  plus: 'for r in report["XXlayersXX"]:'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'for r in report["layers"]:'
  plus: 'for r in report["LAYERS"]:'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"{r[''name'']:<28}{100 * r[''spike_agreement'']:>8.2f}%"'
  plus: 'None)'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"{r[''name'']:<28}{100 * r[''spike_agreement'']:>8.2f}%"'
  plus: 'f"{r[''XXnameXX'']:<28}{100 * r[''spike_agreement'']:>8.2f}%"'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"{r[''name'']:<28}{100 * r[''spike_agreement'']:>8.2f}%"'
  plus: 'f"{r[''NAME'']:<28}{100 * r[''spike_agreement'']:>8.2f}%"'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"{r[''name'']:<28}{100 * r[''spike_agreement'']:>8.2f}%"'
  plus: 'f"{r[''name'']:<28}{100 / r[''spike_agreement'']:>8.2f}%"'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"{r[''name'']:<28}{100 * r[''spike_agreement'']:>8.2f}%"'
  plus: 'f"{r[''name'']:<28}{101 * r[''spike_agreement'']:>8.2f}%"'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"{r[''name'']:<28}{100 * r[''spike_agreement'']:>8.2f}%"'
  plus: 'f"{r[''name'']:<28}{100 * r[''XXspike_agreementXX'']:>8.2f}%"'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"{r[''name'']:<28}{100 * r[''spike_agreement'']:>8.2f}%"'
  plus: 'f"{r[''name'']:<28}{100 * r[''SPIKE_AGREEMENT'']:>8.2f}%"'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"{100 * r[''spike_agreement_end_to_end'']:>10.2f}%"'
  plus: 'f"{100 / r[''spike_agreement_end_to_end'']:>10.2f}%"'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"{100 * r[''spike_agreement_end_to_end'']:>10.2f}%"'
  plus: 'f"{101 * r[''spike_agreement_end_to_end'']:>10.2f}%"'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"{100 * r[''spike_agreement_end_to_end'']:>10.2f}%"'
  plus: 'f"{100 * r[''XXspike_agreement_end_to_endXX'']:>10.2f}%"'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"{100 * r[''spike_agreement_end_to_end'']:>10.2f}%"'
  plus: 'f"{100 * r[''SPIKE_AGREEMENT_END_TO_END'']:>10.2f}%"'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"{r[''firing_rate_float'']:>8.3f}{r[''firing_rate_quant'']:>8.3f}"'
  plus: 'f"{r[''XXfiring_rate_floatXX'']:>8.3f}{r[''firing_rate_quant'']:>8.3f}"'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"{r[''firing_rate_float'']:>8.3f}{r[''firing_rate_quant'']:>8.3f}"'
  plus: 'f"{r[''FIRING_RATE_FLOAT'']:>8.3f}{r[''firing_rate_quant'']:>8.3f}"'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"{r[''firing_rate_float'']:>8.3f}{r[''firing_rate_quant'']:>8.3f}"'
  plus: 'f"{r[''firing_rate_float'']:>8.3f}{r[''XXfiring_rate_quantXX'']:>8.3f}"'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"{r[''firing_rate_float'']:>8.3f}{r[''firing_rate_quant'']:>8.3f}"'
  plus: 'f"{r[''firing_rate_float'']:>8.3f}{r[''FIRING_RATE_QUANT'']:>8.3f}"'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"{r[''membrane_rmse_isolated'']:>10.4f}"'
  plus: 'f"{r[''XXmembrane_rmse_isolatedXX'']:>10.4f}"'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"{r[''membrane_rmse_isolated'']:>10.4f}"'
  plus: 'f"{r[''MEMBRANE_RMSE_ISOLATED'']:>10.4f}"'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"{r[''saturation_current'']:>5}/{r[''saturation_membrane'']}")'
  plus: 'f"{r[''XXsaturation_currentXX'']:>5}/{r[''saturation_membrane'']}")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"{r[''saturation_current'']:>5}/{r[''saturation_membrane'']}")'
  plus: 'f"{r[''SATURATION_CURRENT'']:>5}/{r[''saturation_membrane'']}")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"{r[''saturation_current'']:>5}/{r[''saturation_membrane'']}")'
  plus: 'f"{r[''saturation_current'']:>5}/{r[''XXsaturation_membraneXX'']}")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"{r[''saturation_current'']:>5}/{r[''saturation_membrane'']}")'
  plus: 'f"{r[''saturation_current'']:>5}/{r[''SATURATION_MEMBRANE'']}")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'a, i = report["actions"], report["integrator"]'
  plus: 'a, i = None'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'a, i = report["actions"], report["integrator"]'
  plus: 'a, i = report["XXactionsXX"], report["integrator"]'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'a, i = report["actions"], report["integrator"]'
  plus: 'a, i = report["ACTIONS"], report["integrator"]'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'a, i = report["actions"], report["integrator"]'
  plus: 'a, i = report["actions"], report["XXintegratorXX"]'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'a, i = report["actions"], report["integrator"]'
  plus: 'a, i = report["actions"], report["INTEGRATOR"]'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'sens = report["float_input_sensitivity"]'
  plus: 'sens = None'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'sens = report["float_input_sensitivity"]'
  plus: 'sens = report["XXfloat_input_sensitivityXX"]'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'sens = report["float_input_sensitivity"]'
  plus: 'sens = report["FLOAT_INPUT_SENSITIVITY"]'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'lines.append(f"float model on the quantised inputs alone: action rmse "'
  plus: 'lines.append(None)'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"spike agreement " + ", ".join(f"{100 * a:.2f}%" for a in'
  plus: 'f"spike agreement " - ", ".join(f"{100 * a:.2f}%" for a in'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"{sens[''actions_rmse'']:.4f} ({sens[''rmse_pct_of_range'']:.2f} % of range), "'
  plus: 'f"{sens[''XXactions_rmseXX'']:.4f} ({sens[''rmse_pct_of_range'']:.2f} % of range), "'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"{sens[''actions_rmse'']:.4f} ({sens[''rmse_pct_of_range'']:.2f} % of range), "'
  plus: 'f"{sens[''ACTIONS_RMSE'']:.4f} ({sens[''rmse_pct_of_range'']:.2f} % of range), "'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"{sens[''actions_rmse'']:.4f} ({sens[''rmse_pct_of_range'']:.2f} % of range), "'
  plus: 'f"{sens[''actions_rmse'']:.4f} ({sens[''XXrmse_pct_of_rangeXX'']:.2f} % of range), "'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"{sens[''actions_rmse'']:.4f} ({sens[''rmse_pct_of_range'']:.2f} % of range), "'
  plus: 'f"{sens[''actions_rmse'']:.4f} ({sens[''RMSE_PCT_OF_RANGE'']:.2f} % of range), "'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"spike agreement " + ", ".join(f"{100 * a:.2f}%" for a in'
  plus: 'f"spike agreement " + ", ".join(None))'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"spike agreement " + ", ".join(f"{100 * a:.2f}%" for a in'
  plus: 'f"spike agreement " + "XX, XX".join(f"{100 * a:.2f}%" for a in'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"spike agreement " + ", ".join(f"{100 * a:.2f}%" for a in'
  plus: 'f"spike agreement " + ", ".join(f"{100 / a:.2f}%" for a in'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"spike agreement " + ", ".join(f"{100 * a:.2f}%" for a in'
  plus: 'f"spike agreement " + ", ".join(f"{101 * a:.2f}%" for a in'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'sens["spike_agreement"]))'
  plus: 'sens["XXspike_agreementXX"]))'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'sens["spike_agreement"]))'
  plus: 'sens["SPIKE_AGREEMENT"]))'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'lines.append(f"integrator (folded tail) on the float spikes: action rmse "'
  plus: 'lines.append(None)'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"{i[''actions_rmse_pct_of_range_isolated'']:.2f} % of range; saturations "'
  plus: 'f"{i[''XXactions_rmse_pct_of_range_isolatedXX'']:.2f} % of range; saturations "'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"{i[''actions_rmse_pct_of_range_isolated'']:.2f} % of range; saturations "'
  plus: 'f"{i[''ACTIONS_RMSE_PCT_OF_RANGE_ISOLATED'']:.2f} % of range; saturations "'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"{i[''saturation_current'']}/{i[''saturation_membrane'']}/"'
  plus: 'f"{i[''XXsaturation_currentXX'']}/{i[''saturation_membrane'']}/"'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"{i[''saturation_current'']}/{i[''saturation_membrane'']}/"'
  plus: 'f"{i[''SATURATION_CURRENT'']}/{i[''saturation_membrane'']}/"'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"{i[''saturation_current'']}/{i[''saturation_membrane'']}/"'
  plus: 'f"{i[''saturation_current'']}/{i[''XXsaturation_membraneXX'']}/"'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"{i[''saturation_current'']}/{i[''saturation_membrane'']}/"'
  plus: 'f"{i[''saturation_current'']}/{i[''SATURATION_MEMBRANE'']}/"'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"{i[''saturation_output'']}")'
  plus: 'f"{i[''XXsaturation_outputXX'']}")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"{i[''saturation_output'']}")'
  plus: 'f"{i[''SATURATION_OUTPUT'']}")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'lines.append(f"actions end to end: rmse {a[''rmse'']:.4f} ({a[''rmse_pct_of_range'']:.2f} % of "'
  plus: 'lines.append(None)'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'lines.append(f"actions end to end: rmse {a[''rmse'']:.4f} ({a[''rmse_pct_of_range'']:.2f} % of "'
  plus: 'lines.append(f"actions end to end: rmse {a[''XXrmseXX'']:.4f} ({a[''rmse_pct_of_range'']:.2f} % of "'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'lines.append(f"actions end to end: rmse {a[''rmse'']:.4f} ({a[''rmse_pct_of_range'']:.2f} % of "'
  plus: 'lines.append(f"actions end to end: rmse {a[''RMSE'']:.4f} ({a[''rmse_pct_of_range'']:.2f} % of "'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'lines.append(f"actions end to end: rmse {a[''rmse'']:.4f} ({a[''rmse_pct_of_range'']:.2f} % of "'
  plus: 'lines.append(f"actions end to end: rmse {a[''rmse'']:.4f} ({a[''XXrmse_pct_of_rangeXX'']:.2f} % of "'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'lines.append(f"actions end to end: rmse {a[''rmse'']:.4f} ({a[''rmse_pct_of_range'']:.2f} % of "'
  plus: 'lines.append(f"actions end to end: rmse {a[''rmse'']:.4f} ({a[''RMSE_PCT_OF_RANGE'']:.2f} % of "'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"range, worst dim), max abs {a[''max_abs'']:.4f}")'
  plus: 'f"range, worst dim), max abs {a[''XXmax_absXX'']:.4f}")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'f"range, worst dim), max abs {a[''max_abs'']:.4f}")'
  plus: 'f"range, worst dim), max abs {a[''MAX_ABS'']:.4f}")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'return "\n".join(lines)'
  plus: 'return "\n".join(None)'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: format_report
  minus: 'return "\n".join(lines)'
  plus: 'return "XX\nXX".join(lines)'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_table_prints_every_figure_in_its_column'
- module: quantize/report.py
  function: plot_report
  minus: 'ax = axes[1]'
  plus: 'ax = axes[2]'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.bar(x - 0.2, [r["firing_rate_float"] for r in layers], 0.4, label="float")'
  plus: 'ax.bar(x - 0.2, [r["firing_rate_float"] for r in layers], 0.4, label=None)'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.bar(x - 0.2, [r["firing_rate_float"] for r in layers], 0.4, label="float")'
  plus: 'ax.bar([r["firing_rate_float"] for r in layers], 0.4, label="float")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.bar(x - 0.2, [r["firing_rate_float"] for r in layers], 0.4, label="float")'
  plus: 'ax.bar(x - 0.2, 0.4, label="float")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.bar(x - 0.2, [r["firing_rate_float"] for r in layers], 0.4, label="float")'
  plus: 'ax.bar(x - 0.2, [r["firing_rate_float"] for r in layers], label="float")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.bar(x - 0.2, [r["firing_rate_float"] for r in layers], 0.4, label="float")'
  plus: 'ax.bar(x - 0.2, [r["firing_rate_float"] for r in layers], 0.4, )'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.bar(x - 0.2, [r["firing_rate_float"] for r in layers], 0.4, label="float")'
  plus: 'ax.bar(x + 0.2, [r["firing_rate_float"] for r in layers], 0.4, label="float")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.bar(x - 0.2, [r["firing_rate_float"] for r in layers], 0.4, label="float")'
  plus: 'ax.bar(x - 1.2, [r["firing_rate_float"] for r in layers], 0.4, label="float")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.bar(x - 0.2, [r["firing_rate_float"] for r in layers], 0.4, label="float")'
  plus: 'ax.bar(x - 0.2, [r["firing_rate_float"] for r in layers], 1.4, label="float")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.bar(x - 0.2, [r["firing_rate_float"] for r in layers], 0.4, label="float")'
  plus: 'ax.bar(x - 0.2, [r["firing_rate_float"] for r in layers], 0.4, label="XXfloatXX")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.bar(x - 0.2, [r["firing_rate_float"] for r in layers], 0.4, label="float")'
  plus: 'ax.bar(x - 0.2, [r["firing_rate_float"] for r in layers], 0.4, label="FLOAT")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.bar(x + 0.2, [r["firing_rate_quant"] for r in layers], 0.4, label="integer")'
  plus: 'ax.bar(x + 0.2, [r["firing_rate_quant"] for r in layers], 0.4, label=None)'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.bar(x + 0.2, [r["firing_rate_quant"] for r in layers], 0.4, label="integer")'
  plus: 'ax.bar([r["firing_rate_quant"] for r in layers], 0.4, label="integer")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.bar(x + 0.2, [r["firing_rate_quant"] for r in layers], 0.4, label="integer")'
  plus: 'ax.bar(x + 0.2, 0.4, label="integer")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.bar(x + 0.2, [r["firing_rate_quant"] for r in layers], 0.4, label="integer")'
  plus: 'ax.bar(x + 0.2, [r["firing_rate_quant"] for r in layers], label="integer")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.bar(x + 0.2, [r["firing_rate_quant"] for r in layers], 0.4, label="integer")'
  plus: 'ax.bar(x + 0.2, [r["firing_rate_quant"] for r in layers], 0.4, )'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'names = [r["name"].replace("mlp_resnet_blocks.", "block ").replace(".ffn.2", "")'
  plus: 'names = [r["name"].replace("XXmlp_resnet_blocks.XX", "block ").replace(".ffn.2", "")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'names = [r["name"].replace("mlp_resnet_blocks.", "block ").replace(".ffn.2", "")'
  plus: 'names = [r["name"].replace("MLP_RESNET_BLOCKS.", "block ").replace(".ffn.2", "")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'names = [r["name"].replace("mlp_resnet_blocks.", "block ").replace(".ffn.2", "")'
  plus: 'names = [r["name"].replace("mlp_resnet_blocks.", "XXblock XX").replace(".ffn.2", "")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'names = [r["name"].replace("mlp_resnet_blocks.", "block ").replace(".ffn.2", "")'
  plus: 'names = [r["name"].replace("mlp_resnet_blocks.", "BLOCK ").replace(".ffn.2", "")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'names = [r["name"].replace("mlp_resnet_blocks.", "block ").replace(".ffn.2", "")'
  plus: 'names = [r["name"].replace("mlp_resnet_blocks.", "block ").replace("XX.ffn.2XX", "")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'names = [r["name"].replace("mlp_resnet_blocks.", "block ").replace(".ffn.2", "")'
  plus: 'names = [r["name"].replace("mlp_resnet_blocks.", "block ").replace(".FFN.2", "")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'names = [r["name"].replace("mlp_resnet_blocks.", "block ").replace(".ffn.2", "")'
  plus: 'names = [r["name"].replace("mlp_resnet_blocks.", "block ").replace(".ffn.2", "XXXX")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'matplotlib.use("Agg")'
  plus: 'matplotlib.use("agg")'
  disposition: 'equivalent (matplotlib resolves backend names case-insensitively: agg is Agg, the PNG is the same)'
- module: quantize/report.py
  function: plot_report
  minus: 'fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))'
  plus: 'fig, axes = plt.subplots(1, 3, figsize=None)'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))'
  plus: 'fig, axes = plt.subplots(3, figsize=(13, 3.8))'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))'
  plus: 'fig, axes = plt.subplots(1, 3, )'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))'
  plus: 'fig, axes = plt.subplots(1, 4, figsize=(13, 3.8))'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))'
  plus: 'fig, axes = plt.subplots(1, 3, figsize=(14, 3.8))'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))'
  plus: 'fig, axes = plt.subplots(1, 3, figsize=(13, 4.8))'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'matplotlib.use("Agg")'
  plus: 'matplotlib.use("AGG")'
  disposition: 'equivalent (matplotlib resolves backend names case-insensitively: AGG is Agg, the PNG is the same)'
- module: quantize/report.py
  function: plot_report
  minus: 'ax = axes[0]'
  plus: 'ax = axes[1]'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.bar(x - 0.2, [100 * r["spike_agreement"] for r in layers], 0.4, label="layer-isolated")'
  plus: 'ax.bar(x - 0.2, [100 * r["spike_agreement"] for r in layers], 0.4, label=None)'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.bar(x - 0.2, [100 * r["spike_agreement"] for r in layers], 0.4, label="layer-isolated")'
  plus: 'ax.bar([100 * r["spike_agreement"] for r in layers], 0.4, label="layer-isolated")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.bar(x - 0.2, [100 * r["spike_agreement"] for r in layers], 0.4, label="layer-isolated")'
  plus: 'ax.bar(x - 0.2, 0.4, label="layer-isolated")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.bar(x - 0.2, [100 * r["spike_agreement"] for r in layers], 0.4, label="layer-isolated")'
  plus: 'ax.bar(x - 0.2, [100 * r["spike_agreement"] for r in layers], label="layer-isolated")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.bar(x - 0.2, [100 * r["spike_agreement"] for r in layers], 0.4, label="layer-isolated")'
  plus: 'ax.bar(x - 0.2, [100 * r["spike_agreement"] for r in layers], 0.4, )'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.bar(x - 0.2, [100 * r["spike_agreement"] for r in layers], 0.4, label="layer-isolated")'
  plus: 'ax.bar(x + 0.2, [100 * r["spike_agreement"] for r in layers], 0.4, label="layer-isolated")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.bar(x - 0.2, [100 * r["spike_agreement"] for r in layers], 0.4, label="layer-isolated")'
  plus: 'ax.bar(x - 1.2, [100 * r["spike_agreement"] for r in layers], 0.4, label="layer-isolated")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.bar(x - 0.2, [100 * r["spike_agreement"] for r in layers], 0.4, label="layer-isolated")'
  plus: 'ax.bar(x - 0.2, [100 / r["spike_agreement"] for r in layers], 0.4, label="layer-isolated")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.bar(x - 0.2, [100 * r["spike_agreement"] for r in layers], 0.4, label="layer-isolated")'
  plus: 'ax.bar(x - 0.2, [101 * r["spike_agreement"] for r in layers], 0.4, label="layer-isolated")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.bar(x - 0.2, [100 * r["spike_agreement"] for r in layers], 0.4, label="layer-isolated")'
  plus: 'ax.bar(x - 0.2, [100 * r["spike_agreement"] for r in layers], 1.4, label="layer-isolated")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.bar(x - 0.2, [100 * r["spike_agreement"] for r in layers], 0.4, label="layer-isolated")'
  plus: 'ax.bar(x - 0.2, [100 * r["spike_agreement"] for r in layers], 0.4, label="XXlayer-isolatedXX")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.bar(x - 0.2, [100 * r["spike_agreement"] for r in layers], 0.4, label="layer-isolated")'
  plus: 'ax.bar(x - 0.2, [100 * r["spike_agreement"] for r in layers], 0.4, label="LAYER-ISOLATED")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'label="end to end")'
  plus: 'label=None)'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.bar(x + 0.2, [100 * r["spike_agreement_end_to_end"] for r in layers], 0.4,'
  plus: 'ax.bar([100 * r["spike_agreement_end_to_end"] for r in layers], 0.4,'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.set_ylim(min(90, *(100 * r["spike_agreement_end_to_end"] for r in layers)) - 1, 100.5)'
  plus: 'ax.set_ylim(min(90, *(100 * r["spike_agreement_end_to_end"] for r in layers)) - 1, )'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.set_ylim(min(90, *(100 * r["spike_agreement_end_to_end"] for r in layers)) - 1, 100.5)'
  plus: 'ax.set_ylim(min(90, *(100 * r["spike_agreement_end_to_end"] for r in layers)) + 1, 100.5)'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'names = [r["name"].replace("mlp_resnet_blocks.", "block ").replace(".ffn.2", "")'
  plus: 'names = None'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.set_ylim(min(90, *(100 * r["spike_agreement_end_to_end"] for r in layers)) - 1, 100.5)'
  plus: 'ax.set_ylim(min(*(100 * r["spike_agreement_end_to_end"] for r in layers)) - 1, 100.5)'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.set_ylim(min(90, *(100 * r["spike_agreement_end_to_end"] for r in layers)) - 1, 100.5)'
  plus: 'ax.set_ylim(min(91, *(100 * r["spike_agreement_end_to_end"] for r in layers)) - 1, 100.5)'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.set_ylim(min(90, *(100 * r["spike_agreement_end_to_end"] for r in layers)) - 1, 100.5)'
  plus: 'ax.set_ylim(min(90, *(100 / r["spike_agreement_end_to_end"] for r in layers)) - 1, 100.5)'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.set_ylim(min(90, *(100 * r["spike_agreement_end_to_end"] for r in layers)) - 1, 100.5)'
  plus: 'ax.set_ylim(min(90, *(101 * r["spike_agreement_end_to_end"] for r in layers)) - 1, 100.5)'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.set_ylim(min(90, *(100 * r["spike_agreement_end_to_end"] for r in layers)) - 1, 100.5)'
  plus: 'ax.set_ylim(min(90, *(100 * r["spike_agreement_end_to_end"] for r in layers)) - 2, 100.5)'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.set_ylim(min(90, *(100 * r["spike_agreement_end_to_end"] for r in layers)) - 1, 100.5)'
  plus: 'ax.set_ylim(min(90, *(100 * r["spike_agreement_end_to_end"] for r in layers)) - 1, 101.5)'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.set_xticks(x, names)'
  plus: 'ax.set_xticks(x, None)'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.set_xticks(x, names)'
  plus: 'ax.set_xticks(x, )'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.set_ylabel("spike agreement (%)")'
  plus: 'ax.set_ylabel(None)'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.set_ylabel("spike agreement (%)")'
  plus: 'ax.set_ylabel("XXspike agreement (%)XX")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.set_ylabel("spike agreement (%)")'
  plus: 'ax.set_ylabel("SPIKE AGREEMENT (%)")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.legend(loc="lower left")'
  plus: 'ax.legend(loc=None)'
  disposition: 'cosmetic (the legend of the agreement panel moves to the corner matplotlib finds best)'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.bar(x + 0.2, [r["firing_rate_quant"] for r in layers], 0.4, label="integer")'
  plus: 'ax.bar(x - 0.2, [r["firing_rate_quant"] for r in layers], 0.4, label="integer")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.bar(x + 0.2, [r["firing_rate_quant"] for r in layers], 0.4, label="integer")'
  plus: 'ax.bar(x + 1.2, [r["firing_rate_quant"] for r in layers], 0.4, label="integer")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.bar(x + 0.2, [r["firing_rate_quant"] for r in layers], 0.4, label="integer")'
  plus: 'ax.bar(x + 0.2, [r["XXfiring_rate_quantXX"] for r in layers], 0.4, label="integer")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.bar(x + 0.2, [r["firing_rate_quant"] for r in layers], 0.4, label="integer")'
  plus: 'ax.bar(x + 0.2, [r["FIRING_RATE_QUANT"] for r in layers], 0.4, label="integer")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.bar(x + 0.2, [r["firing_rate_quant"] for r in layers], 0.4, label="integer")'
  plus: 'ax.bar(x + 0.2, [r["firing_rate_quant"] for r in layers], 1.4, label="integer")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.bar(x + 0.2, [r["firing_rate_quant"] for r in layers], 0.4, label="integer")'
  plus: 'ax.bar(x + 0.2, [r["firing_rate_quant"] for r in layers], 0.4, label="XXintegerXX")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.bar(x + 0.2, [r["firing_rate_quant"] for r in layers], 0.4, label="integer")'
  plus: 'ax.bar(x + 0.2, [r["firing_rate_quant"] for r in layers], 0.4, label="INTEGER")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.set_xticks(x, names)'
  plus: 'ax.set_xticks(None, names)'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.set_xticks(x, names)'
  plus: 'ax.set_xticks(names)'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.set_ylabel("firing rate")'
  plus: 'ax.set_ylabel(None)'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.set_ylabel("firing rate")'
  plus: 'ax.set_ylabel("XXfiring rateXX")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.set_ylabel("firing rate")'
  plus: 'ax.set_ylabel("FIRING RATE")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax = axes[2]'
  plus: 'ax = None'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax = axes[2]'
  plus: 'ax = axes[3]'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'af, aq = plot["act_f"].reshape(-1), plot["act_q"].reshape(-1)'
  plus: 'af, aq = None'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'af, aq = plot["act_f"].reshape(-1), plot["act_q"].reshape(-1)'
  plus: 'af, aq = plot["act_f"].reshape(None), plot["act_q"].reshape(-1)'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'af, aq = plot["act_f"].reshape(-1), plot["act_q"].reshape(-1)'
  plus: 'af, aq = plot["XXact_fXX"].reshape(-1), plot["act_q"].reshape(-1)'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'af, aq = plot["act_f"].reshape(-1), plot["act_q"].reshape(-1)'
  plus: 'af, aq = plot["ACT_F"].reshape(-1), plot["act_q"].reshape(-1)'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'af, aq = plot["act_f"].reshape(-1), plot["act_q"].reshape(-1)'
  plus: 'af, aq = plot["act_f"].reshape(+1), plot["act_q"].reshape(-1)'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'af, aq = plot["act_f"].reshape(-1), plot["act_q"].reshape(-1)'
  plus: 'af, aq = plot["act_f"].reshape(-2), plot["act_q"].reshape(-1)'
  disposition: 'equivalent (numpy reads any negative size as the rest of the array, like -1)'
- module: quantize/report.py
  function: plot_report
  minus: 'af, aq = plot["act_f"].reshape(-1), plot["act_q"].reshape(-1)'
  plus: 'af, aq = plot["act_f"].reshape(-1), plot["act_q"].reshape(None)'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'af, aq = plot["act_f"].reshape(-1), plot["act_q"].reshape(-1)'
  plus: 'af, aq = plot["act_f"].reshape(-1), plot["XXact_qXX"].reshape(-1)'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'af, aq = plot["act_f"].reshape(-1), plot["act_q"].reshape(-1)'
  plus: 'af, aq = plot["act_f"].reshape(-1), plot["ACT_Q"].reshape(-1)'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'af, aq = plot["act_f"].reshape(-1), plot["act_q"].reshape(-1)'
  plus: 'af, aq = plot["act_f"].reshape(-1), plot["act_q"].reshape(+1)'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'af, aq = plot["act_f"].reshape(-1), plot["act_q"].reshape(-1)'
  plus: 'af, aq = plot["act_f"].reshape(-1), plot["act_q"].reshape(-2)'
  disposition: 'equivalent (numpy reads any negative size as the rest of the array, like -1)'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.plot(af, aq, ".", ms=2, alpha=0.5)'
  plus: 'ax.plot(None, aq, ".", ms=2, alpha=0.5)'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.plot(af, aq, ".", ms=2, alpha=0.5)'
  plus: 'ax.plot(af, None, ".", ms=2, alpha=0.5)'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.plot(af, aq, ".", ms=2, alpha=0.5)'
  plus: 'ax.plot(af, aq, None, ms=2, alpha=0.5)'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.plot(af, aq, ".", ms=2, alpha=0.5)'
  plus: 'ax.plot(af, aq, ".", ms=None, alpha=0.5)'
  disposition: 'cosmetic (the scatter''s points take matplotlib''s default marker size)'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.plot(af, aq, ".", ms=2, alpha=0.5)'
  plus: 'ax.plot(af, aq, ".", ms=2, alpha=None)'
  disposition: 'cosmetic (the scatter''s points are drawn opaque)'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.plot(af, aq, ".", ms=2, alpha=0.5)'
  plus: 'ax.plot(aq, ".", ms=2, alpha=0.5)'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.plot(af, aq, ".", ms=2, alpha=0.5)'
  plus: 'ax.plot(af, ".", ms=2, alpha=0.5)'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.plot(af, aq, ".", ms=2, alpha=0.5)'
  plus: 'ax.plot(af, aq, ms=2, alpha=0.5)'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.plot(af, aq, ".", ms=2, alpha=0.5)'
  plus: 'ax.plot(af, aq, ".", alpha=0.5)'
  disposition: 'cosmetic (the scatter''s points take matplotlib''s default marker size)'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.plot(af, aq, ".", ms=2, alpha=0.5)'
  plus: 'ax.plot(af, aq, ".", ms=2, )'
  disposition: 'cosmetic (the scatter''s points are drawn opaque)'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.plot(af, aq, ".", ms=2, alpha=0.5)'
  plus: 'ax.plot(af, aq, "XX.XX", ms=2, alpha=0.5)'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.plot(af, aq, ".", ms=2, alpha=0.5)'
  plus: 'ax.plot(af, aq, ".", ms=3, alpha=0.5)'
  disposition: 'cosmetic (the scatter''s points are drawn one size larger)'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.plot(af, aq, ".", ms=2, alpha=0.5)'
  plus: 'ax.plot(af, aq, ".", ms=2, alpha=1.5)'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'lo, hi = float(min(af.min(), aq.min())), float(max(af.max(), aq.max()))'
  plus: 'lo, hi = None'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'lo, hi = float(min(af.min(), aq.min())), float(max(af.max(), aq.max()))'
  plus: 'lo, hi = float(None), float(max(af.max(), aq.max()))'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'lo, hi = float(min(af.min(), aq.min())), float(max(af.max(), aq.max()))'
  plus: 'lo, hi = float(min(None, aq.min())), float(max(af.max(), aq.max()))'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'lo, hi = float(min(af.min(), aq.min())), float(max(af.max(), aq.max()))'
  plus: 'lo, hi = float(min(af.min(), None)), float(max(af.max(), aq.max()))'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'lo, hi = float(min(af.min(), aq.min())), float(max(af.max(), aq.max()))'
  plus: 'lo, hi = float(min(aq.min())), float(max(af.max(), aq.max()))'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'lo, hi = float(min(af.min(), aq.min())), float(max(af.max(), aq.max()))'
  plus: 'lo, hi = float(min(af.min(), )), float(max(af.max(), aq.max()))'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'lo, hi = float(min(af.min(), aq.min())), float(max(af.max(), aq.max()))'
  plus: 'lo, hi = float(min(af.min(), aq.min())), float(None)'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'lo, hi = float(min(af.min(), aq.min())), float(max(af.max(), aq.max()))'
  plus: 'lo, hi = float(min(af.min(), aq.min())), float(max(None, aq.max()))'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'lo, hi = float(min(af.min(), aq.min())), float(max(af.max(), aq.max()))'
  plus: 'lo, hi = float(min(af.min(), aq.min())), float(max(af.max(), None))'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'lo, hi = float(min(af.min(), aq.min())), float(max(af.max(), aq.max()))'
  plus: 'lo, hi = float(min(af.min(), aq.min())), float(max(aq.max()))'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'lo, hi = float(min(af.min(), aq.min())), float(max(af.max(), aq.max()))'
  plus: 'lo, hi = float(min(af.min(), aq.min())), float(max(af.max(), ))'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.plot([lo, hi], [lo, hi], "k--", lw=0.8)'
  plus: 'ax.plot(None, [lo, hi], "k--", lw=0.8)'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.plot([lo, hi], [lo, hi], "k--", lw=0.8)'
  plus: 'ax.plot([lo, hi], None, "k--", lw=0.8)'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.plot([lo, hi], [lo, hi], "k--", lw=0.8)'
  plus: 'ax.plot([lo, hi], [lo, hi], None, lw=0.8)'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.plot([lo, hi], [lo, hi], "k--", lw=0.8)'
  plus: 'ax.plot([lo, hi], [lo, hi], "k--", lw=None)'
  disposition: 'cosmetic (the identity line takes matplotlib''s default width)'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.plot([lo, hi], [lo, hi], "k--", lw=0.8)'
  plus: 'ax.plot([lo, hi], "k--", lw=0.8)'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.plot([lo, hi], [lo, hi], "k--", lw=0.8)'
  plus: 'ax.plot([lo, hi], [lo, hi], lw=0.8)'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.plot([lo, hi], [lo, hi], "k--", lw=0.8)'
  plus: 'ax.plot([lo, hi], [lo, hi], "k--", )'
  disposition: 'cosmetic (the identity line takes matplotlib''s default width)'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.plot([lo, hi], [lo, hi], "k--", lw=0.8)'
  plus: 'ax.plot([lo, hi], [lo, hi], "XXk--XX", lw=0.8)'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.plot([lo, hi], [lo, hi], "k--", lw=0.8)'
  plus: 'ax.plot([lo, hi], [lo, hi], "K--", lw=0.8)'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.plot([lo, hi], [lo, hi], "k--", lw=0.8)'
  plus: 'ax.plot([lo, hi], [lo, hi], "k--", lw=1.8)'
  disposition: 'cosmetic (the identity line is drawn wider)'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.set_xlabel("float action")'
  plus: 'ax.set_xlabel(None)'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.set_xlabel("float action")'
  plus: 'ax.set_xlabel("XXfloat actionXX")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.set_xlabel("float action")'
  plus: 'ax.set_xlabel("FLOAT ACTION")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.set_ylabel("integer action (dequantised)")'
  plus: 'ax.set_ylabel(None)'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.set_ylabel("integer action (dequantised)")'
  plus: 'ax.set_ylabel("XXinteger action (dequantised)XX")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.set_ylabel("integer action (dequantised)")'
  plus: 'ax.set_ylabel("INTEGER ACTION (DEQUANTISED)")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.set_title(f"RMSE {report[''actions''][''rmse'']:.4f} "'
  plus: 'ax.set_title(None)'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.set_title(f"RMSE {report[''actions''][''rmse'']:.4f} "'
  plus: 'ax.set_title(f"RMSE {report[''XXactionsXX''][''rmse'']:.4f} "'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.set_title(f"RMSE {report[''actions''][''rmse'']:.4f} "'
  plus: 'ax.set_title(f"RMSE {report[''ACTIONS''][''rmse'']:.4f} "'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.set_title(f"RMSE {report[''actions''][''rmse'']:.4f} "'
  plus: 'ax.set_title(f"RMSE {report[''actions''][''XXrmseXX'']:.4f} "'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'ax.set_title(f"RMSE {report[''actions''][''rmse'']:.4f} "'
  plus: 'ax.set_title(f"RMSE {report[''actions''][''RMSE'']:.4f} "'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'f"({report[''actions''][''rmse_pct_of_range'']:.2f} % of range)")'
  plus: 'f"({report[''XXactionsXX''][''rmse_pct_of_range'']:.2f} % of range)")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'f"({report[''actions''][''rmse_pct_of_range'']:.2f} % of range)")'
  plus: 'f"({report[''ACTIONS''][''rmse_pct_of_range'']:.2f} % of range)")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'f"({report[''actions''][''rmse_pct_of_range'']:.2f} % of range)")'
  plus: 'f"({report[''actions''][''XXrmse_pct_of_rangeXX'']:.2f} % of range)")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'f"({report[''actions''][''rmse_pct_of_range'']:.2f} % of range)")'
  plus: 'f"({report[''actions''][''RMSE_PCT_OF_RANGE'']:.2f} % of range)")'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'fig.savefig(path, dpi=110)'
  plus: 'fig.savefig(None, dpi=110)'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'fig.savefig(path, dpi=110)'
  plus: 'fig.savefig(path, dpi=None)'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'fig.savefig(path, dpi=110)'
  plus: 'fig.savefig(dpi=110)'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'fig.savefig(path, dpi=110)'
  plus: 'fig.savefig(path, )'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'fig.savefig(path, dpi=110)'
  plus: 'fig.savefig(path, dpi=111)'
  disposition: 'killed by tests/test_quantizer.py::test_the_report_figure_shows_agreements_rates_and_actions'
- module: quantize/report.py
  function: plot_report
  minus: 'plt.close(fig)'
  plus: 'plt.close(None)'
  disposition: 'equivalent (plt.close(None) closes the current figure, which is this one)'
