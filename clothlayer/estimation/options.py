"""The options of :func:`clothlayer.estimation.estimate_body`: what a studio engineer may set.

Everything else the stages use is a named constant in the stage module that uses it, with the
measurement behind its value (``docs/estimation.md`` lists them): the options are the machine's
resources, the effort (speed against fit), how deep inside the clothing the body sits, whether
the data model hands, and how noisy the capture is.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class EstimationOptions:
    """What a user may set in :func:`estimate_body` (stored untouched).

    The defaults are the one protocol the service's ingest job and every report run (the
    crane and known-truth reports measured them).

    Attributes
    ----------
    init_iterations : int
        Adam steps on frame 0 per facing candidate (half the root alone, half the pose),
        and again for frame 0's full fit (half the pose, half with the shape freed); the arm
        placement's steps scale with it (:meth:`scaled`). More is slower and finds the start
        more surely.
    track_iterations : int
        Adam steps per tracked frame (after the L-BFGS step onto the carried body, whose
        steps scale with it).
    refine_iterations : int
        Adam steps of the key-frame shape fit and of each smoothing chunk; the containment
        refits' steps scale with it.
    margin : float
        Metres the body keeps inside the clothing: more for thick clothing (a coat, a
        padded suit), whose inside surface lies that far under the captured one.
    threads : int
        torch threads. One by default, for a worker that shares its machine: the tensors are
        small (1,229 body vertices), and when another job holds a core each parallel step
        waits for the thread that lost it (posing forward and backward took 3-6 times as long
        with two threads as with one at load 5, ``bench/bench_estimation_posing.py`` run
        beside other jobs; crane's tracking went from 0.5 to 3 s per frame). On an idle
        machine two are 15 % faster (the 8-frame known-truth skirt: 31.0 against 36.4 s,
        ``bench/bench_estimation.py``): set 2 for a machine of its own.
    hand_weight : float
        Weight of hand vertices in the body-side terms: captured hands are blobs that
        Anny's spread fingers poke out of (FACTS), so they count 10 % by default; 1 for
        data whose hands are modelled (synthetic captures).
    lowpass_frames : int
        Frames of a centred moving average of every pose and translation after the
        smoothing pass (0 or 1: off); the containment pass then pulls back in what it
        moved out. On a real capture the per-frame fits jitter more than the clothing does
        (crane: 13.2 against 9.0 mm mean second difference), and the regression from motion
        learns the jitter: with the body averaged over 5 frames after the fact crane's
        E_pred fell from 5.79 to 4.31 mm, PCA-40 from 2.90 to 2.45 (crane report, 00444d4).
        Here, before the containment pass, most of it is undone on crane: the averaged body
        poked out (worst frame 19.0 % outside), the pass refitted every chunk, and the
        body's jitter went 13.24 -> 13.04 mm only (E_pred 5.47 with this and
        ``FRAME0_LEARNING_RATE``'s change together; 28bb2e0). It blurs real motion too: on
        the known-truth captures, which have no capture noise, the tight sequences' mean
        body error rose from 11.6 to 12.4 mm. 0 for captures without noise.
    """

    init_iterations: int = 120
    track_iterations: int = 20
    refine_iterations: int = 60
    margin: float = 0.003
    threads: int = 1
    hand_weight: float = 0.1
    lowpass_frames: int = 5

    def scaled(self, steps: int, option: str) -> int:
        """A stage's step count that follows one option's effort.

        The stages without an option of their own (the arm placement, the tracking's L-BFGS
        step, the containment refits) belong to a phase that has one; ``steps``, their count
        at the defaults, is scaled by that option's value over its default, so asking for
        less (or more) effort asks it of the whole phase. At the defaults it is ``steps``.

        Parameters
        ----------
        steps : int
            The stage's steps at the default options.
        option : str
            ``init_iterations``, ``track_iterations`` or ``refine_iterations``.

        Returns
        -------
        int
            At least 1.
        """
        default = getattr(_DEFAULTS, option)
        return max(1, round(steps * getattr(self, option) / default))


_DEFAULTS = EstimationOptions()
