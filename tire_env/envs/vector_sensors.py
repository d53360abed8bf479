"""The sensors of the native vector env (:class:`_VectorSensors`, a part of
:class:`~tire_env.envs.vector.WheelVectorEnv`): every wheel's in-tire accelerometer,
encoder, chassis accelerometer and torque sensor as the rows of one
:class:`~tire_env.envs.sensor_rows.SensorRows` (the single env's sensing with N wheels),
sensed in slices on the env's threads, into the batched estimators."""

from __future__ import annotations

import numpy as np

from estimators.batch import BatchEstimatorPipeline
from tire_env.envs.sensor_rows import SensorRows

_SENSE_ROWS = 1024
"""Wheels sensed together (:meth:`_VectorSensors._sense`): a large batch in slices of this
many keeps the stages' temporaries small without adding numpy calls that matter; each
wheel's numbers do not depend on the slicing."""
_SENSE_MIN = 512
"""Fewest wheels of a slice made smaller to give each thread one (two threads on 1 024
wheels' estimated observations gave 1.15× one thread, on 256 in slices of 128 0.9×)."""


class _VectorSensors:
    """What WheelVectorEnv's sensors hold and do: :attr:`sensors` (N rows) and the
    batched estimator pipeline."""

    def _init_sensing(self) -> None:
        sens = self._tmpl.sensing
        self.tire_spec = sens.tire_spec
        self.sensors = SensorRows(self.num_envs, sens, self.substeps)
        self.pipeline = BatchEstimatorPipeline(self.num_envs, sens.pipeline.config,
                                               sens.load_net)

    @property
    def _rec_arr(self) -> np.ndarray:
        """The physics states the sensors read (the physics kernel records into them)."""
        return self.sensors.rec

    def _reset_sensing(self, idx: np.ndarray, gens: list[list[np.random.Generator]]) -> None:
        self.sensors.reset(idx, gens)
        s = self.state
        rec = self._rec
        rec["angle"][idx, -1] = s.angle[idx]
        rec["omega"][idx, -1] = s.omega[idx]
        rec["half"][idx, -1] = self._out["half_length"][idx]
        rec["ax"][idx, -1] = s.ax[idx]
        rec["torque"][idx, -1] = self._out["wheel_torque"][idx]
        self.pipeline.reset(idx, s.omega[idx])

    # ---- sensors ------------------------------------------------------------------------
    def _sense(self) -> None:
        """Sensing.end_step of every env: sensor samples of the step → estimates.

        Envs at different step indices can use different sample patterns (a fresh
        episode's first step holds one sample more); each pattern is a group.
        """
        sensors = self.sensors
        n_prev = self.n_step - 1
        gids = sensors.sched.lookup(n_prev)
        g0 = int(gids[0])
        if (gids == g0).all():  # (mostly: every wheel on one pattern)
            groups = [(sensors.sched.groups[g0], np.arange(self.num_envs))]
        else:
            groups = [(sensors.sched.groups[g], np.flatnonzero(gids == g))
                      for g in np.unique(gids).tolist()]
        texture = None
        if not sensors.real.ideal and sensors.real.vibration_density:
            texture = self._roads.textures(self._roads.segment(self.state.x))
        sensors.begin(n_prev, texture)
        for g, rows_all in groups:
            # slices of _SENSE_ROWS, smaller where that gives each thread one (but at
            # least _SENSE_MIN wheels: below it a thread's hand-over costs more than it saves)
            k = min(_SENSE_ROWS, max(_SENSE_MIN, -(-rows_all.size // self._threads.count)))
            # the sensor in slices of wheels (over the threads: the streams grow first, so
            # that the slices share nothing), the estimators once for the group
            sensors.ensure(g)
            parts = self._threads.map(
                lambda rows, g=g: sensors.sense(rows, g, n_prev[rows]),
                [rows_all[i:i + k] for i in range(0, rows_all.size, k)])
            out = parts[0] if len(parts) == 1 else np.concatenate(parts, axis=1)
            # times, ADC reading, encoder angle and speed, chassis a_x, torque
            self.pipeline.update(rows_all, out[0], out[1], out[5], out[6], out[7], out[8])
