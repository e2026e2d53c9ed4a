"""Validation cases for a roller on the bottom wall (full model; merged into ``validation.CASES``).

| case          | reference / claim                                   | metric                                 | tolerance |
|---------------|-----------------------------------------------------|----------------------------------------|-----------|
| single_roller | a lone roller in a vertical AC field rolls along a  | max lateral deviation from the chord   | 5 %       |
|               | straight line (paper Sec. III B); it must also turn | start -> end / chord length; and       |           |
|               | over once per period and really translate           | turns per period in [0.9, 1.1], travel |           |
|               |                                                     | >= 0.25 a along the no-slip rolling    |           |
|               |                                                     | direction a Omega x z (cos >= 0.9)     |           |
| wall_rolling  | force-free sphere spun at Omega about a horizontal  | abs(U/(Omega a) / Stokes - 1), mean of | 10 %      |
|               | axis at a fixed gap delta: exact Stokes rolling     | the last 30 % of the run               |           |
|               | speed f_tr / f_tt (``contact.stokes_wall_resistance``:|                                     |           |
|               | bispherical solutions, Goldman, Cox & Brenner 1967) |                                        |           |

wall_rolling (``scenes.roller_cases.wall_rolling``): a mirror pair of spheres (x = L/4 and
3L/4, spun at +Omega and -Omega about y) held at delta = gap a above the bottom wall of a
periodic 12 x 6 a box with a lid at 4 a, free along the wall, no gravity, no field; Re =
Omega a^2 / nu = 0.5, c0 = 10 Omega a, t_end = 4 a^2/nu. The pair is needed: with one spinning
sphere per periodic cell the row drags the fluid between the walls like a belt (measured mean
fluid speed 0.068 Omega a, more than the slip itself), and a larger single-sphere box moved the
answer from 0.048 (6 x 6 x 4 a) to 0.028 (8 x 8 x 6 a). drive = 'spin_held' / 'translate'
measure the coupling force and the drag (translate only with pair = false). Measured at
delta = 0.1 a (exact 0.0523), a = 3 dx, 11,664 particles, 288 steps, ~1.5 CPU-min a run:
SPH alone -0.057; first-version film (h_res = dx) 0.013; 'stokes' model -0.006; default film
over the whole inner region (h_res = a) 0.0534 (+2 %), free-spin torque 1.80 vs exact 1.45.
With the centre on a lattice point instead of a cell corner (shift = 0.5 dx) the default
gives 0.0503 (-3.7 %, torque 1.85): the lattice phase moves the result by ~6 %; a run twice
as long (t_end = 8) gives 0.0498 (-4.7 %; the speed wanders by ~15 % as the 4-7 particles
near the gap come and go); at a = 4 dx (25,344 particles, 512 steps, 254 s) 0.0527 (+0.9 %,
torque 1.87).
At delta = 0.05 a the default gives 0.0589 vs exact 0.0708 (**-17 %, outside 10 %**; torque
2.11 vs 1.66): the 10 % holds at the rest gap, not below it. The tables and the argument are in
``contact``'s docstring.

The travel guard (0.25 a, cos >= 0.9) was set after the first runs: it separates rolling
from the noise-level drift of a rocking or frictionless roller (0.17 a, cos = -0.78).

Reported, not scored (no closed form): the slipping factor V / (Omega a) over the last
periods (paper 0.25-0.3), V / (w a) with w = 2 pi f, the heading error against the plane of
the initial moment, the colloid height s(t)/a per period against the contact rest height
(the paper reports lifting above a), and the smallest height reached (no tunnelling: s
stays above the contact).

Scene: ``scenes.roller_cases.single_roller`` (nondimensional, a = 1, rho0 = nu = 1; drive
parameters in its docstring). The time step is ``timestep.colloid_time_step_limits`` with
the colloid speed bound w a; a ``dt`` option above it is a one-line ConfigError.

Measured (defaults: a = 3 dx, 6 x 5 x 3 a box, 4050 particles, Lambda = 2, 3 periods of 754
acoustic steps, float32, window = periods 2-3; gap model of ``contact``):

| nominal w tau | gap model | turns/period | lateral dev. | travel | V/(Omega a) | V/(w a) | cos vs rolling | mean s/a per period (rest 1.096) |
|---|---|---|---|---|---|---|---|---|
| 2 | off (frictionless) | 1.04 | 24 % | 0.17 a | 0.010 | -- | -0.78 | 1.098, 1.095, 1.094 |
| 2 | film, h_res = dx (first version) | 0.04 (rocks) | 2.1 % | 0.31 a | -- | -- | 0.45 | 1.098, 1.093, 1.096 |
| 3 | film, h_res = dx | 1.04 | 1.4 % | 0.63 a | 0.045 | -- | 0.99 | 1.099, 1.095, 1.093 |
| 4 | film, h_res = dx | 1.01 | 2.1 % | 0.53 a | 0.040 | -- | 0.99 | 1.099, 1.096, 1.090 |
| 3, a = 4 dx (8640 particles) | film, h_res = dx | 1.04 | 0.8 % | 0.57 a | 0.042 | -- | 0.99 | 1.097, 1.108, 1.099 |
| 3 | stokes, h_res = 0.7 a | 1.03 | 4.4 % | 0.34 a | 0.026 | 0.027 | 0.98 | 1.099, 1.095, 1.091 |
| **3 (default)** | **film, h_res = a (default)** | 1.07 | 0.14 % | 1.14 a | **0.078** | 0.083 | 1.00 | 1.098, 1.097, 1.091 |
| 4 | film, h_res = a | 1.03 | 0.54 % | 1.02 a | **0.072** | 0.074 | 1.00 | 1.099, 1.094, 1.087 |
| 2 | film, h_res = a | 0.36 (rocks) | 79 % | 0.09 a | -- | -- | 0.60 | 1.097, 1.094, 1.094 |
So: straight rolling at one turn per period, heading within 5-13 deg of the plane of the
initial moment; with the default gap model the slipping factor is 0.07-0.08, not the paper's
0.25-0.3 (**not met**), and the colloid does not lift (mean height per period within -0.9 %
.. +0.3 % of the rest height). Two reasons it is not the paper's number: the exact Stokes
value for a smooth sphere at the rest gap is only 0.052 (``contact``), and this box holds one
roller per periodic cell, whose spinning drags the fluid along (``wall_rolling``: mean fluid
speed 0.068 Omega a in a 6 x 6 x 4 a cell), which the slip here includes. w tau = 3 / 4 are
224 / 298 Hz for the paper's 60 um nickel spheres; its 20-60 Hz are w tau = 0.27-0.81
(``scenes.roller_cases``), where this drive does not turn the lone roller over.
(The w tau = 2 rows ran before the rigid.py ghost-velocity change of the colloid helper;
the default row was rerun after it with identical numbers.)

With the optional contact friction (``contact`` docstring, 3.; scene option ``wall_friction``,
zeta = 0.94 set beforehand for a slip of 0.275, see ``reproduce.FULL_ROLLER_SETTING``), a = 3 dx,
5 periods, window periods 2-5, float32, load ~2-3 (2026-12-14):

| w tau | cell | turns/period | lateral dev. | V/(w a) | V/(Omega a) | mean fluid speed / (w a) | mean s/a per period (rest 1.096) | wall |
|---|---|---|---|---|---|---|---|---|
| 3 | one roller | 0.67 (loses the field) | 18 % | 0.12 | 0.18 | -- | 1.098 .. 1.090 | 221 s |
| 4 | one roller (belt flow) | 1.00 | -- | 0.28, 0.33, 0.36, 0.37 (periods 2-5) | -- | 0.16 | 1.098 .. 1.075 | 421 s |
| **4** | **pair** (8100 particles) | 1.000 | 4.0 % | **0.309** | 0.309 | 5e-4 | 1.098, 1.086, 1.078, 1.074, 1.075 | 663 s |
| **5** | **pair** | 0.999 | 3.8 % | **0.341** | 0.342 | 1.3e-3 | 1.098, 1.083, 1.069, 1.058, 1.063 | 583 s |
| **6** | **pair** | 1.000 | 2.9 % | **0.376** | 0.376 | 4e-4 | 1.098, 1.076, 1.059, 1.047 | 519 s |

So with a stated friction the lone roller rolls straight at the paper's slip (0.31 at w tau = 4,
0.34 at 5, inside 0.2-0.35; 0.38 at 6, outside), but the slip rises with the drive frequency
where the paper's is flat at 0.25-0.3, and the roller sinks instead of lifting: its mean height
falls by 2-5 % of a over the run, the more the faster it rolls. Sinking compresses the contact
and raises the friction's load factor ((1.096/1.047)^25 = 3.1 at w tau = 6), which is at least
part of the rising slip. What pushes it down is the SPH's vertical hydrodynamic force, and it is
there without friction too: a = 2 dx, pair cell, w tau = 6 (rotational Reynolds number
w a^2 / nu = 10), period-mean f_hydro_z over periods 2-4 = -1.07 / -1.66 / -1.35 W with no
friction (height 1.066 / 1.056 / 1.058 a) and -1.81 / -2.59 / -2.59 W with zeta = 0.94 (1.057 /
1.045 / 1.040 a), W the buoyant weight (``benchmarks/roller_vertical_force.py``).

**The downward force is mostly a resolution (and lid) artefact** (2026-12-21,
``benchmarks/results_roller_vertical_force_cpu.json``). No friction, pair cell, w tau = 6, period
means over periods 1-4, f_hydro_z / W (mean height / a; rest 1.096):

| a / dx | lid | f_hydro_z / W, periods 1-4 | height, periods 1-4 |
|---|---|---|---|
| 2 | 3 a | -0.31, -1.07, -1.66, -1.34 | 1.079, 1.065, 1.055, 1.058 |
| 3 | 3 a | +0.13, -0.06, -0.35, -0.56 | 1.099, 1.095, 1.084, 1.074 |
| 4 | 3 a | +0.36, +0.47, +0.33, +0.21 | 1.096, 1.116, 1.113, 1.102 |
| 2 | 5 a | -0.07, -0.52, -0.75, -0.65 | 1.082, 1.079, 1.072, 1.071 |

At a = 4 dx the frictionless roller lifts (by up to 2 % of a), as the paper reports, where at
2 dx it sinks by 4 %; the lid at 3 a above the wall makes about half of the downward force at
2 dx. Not converged: at every resolution the force drifts downward over the periods while the
cell's flow develops (4 periods are ~1/4 of the viscous time of the 3 a layer). The fluid
under the roller (below its centre, within a of its axis) keeps its density (rho/rho0 1.000-1.008,
4-10 particles at 2 dx), so the force is not a depleted gap. Read with friction (zeta = 0.94,
5 periods), w tau = 6: V/(w a) = 0.376 at 3 dx with the lid at 3 a (table above), 0.280 at 4 dx
(17,280 particles, 5,027 steps, 49 min on one core; mean heights 1.095, 1.094, 1.078, 1.066,
1.055; lateral deviation 5.4 %), 0.289 at 3 dx with the lid at 5 a (11,340 particles, 22 min;
1.099 .. 1.067; 4.9 %). At w tau = 4 the same two give 0.261 (4 dx; heights 1.096 .. 1.069; 5.9 %;
61 min) and 0.273 (3 dx, lid 5 a; 1.099 .. 1.081; 6.0 %; 21 min). So V/(Omega a) over w tau = 4-6
is 0.255-0.278 at 4 dx and 0.266-0.287 at 3 dx with the lid at 5 a: inside the paper's 0.25-0.3
and nearly flat (+9 % and +8 % from 4 to 6, against +22 % at 3 dx with the lid at 3 a). Their
lateral deviation, 4.9-6.0 %, is at or just above this case's 5 % straightness tolerance, and with
the friction they still sink, by 1.5-4 % of a over 5 periods
(``benchmarks/results_roller_slip_resolution_cpu.json``). zeta is still the value fixed for the
3 dx, lid 3 a cell (``reproduce.FULL_ROLLER_SETTING``); these runs did not refit it.

**Over a 3x span of drive frequency** (2026-12-21, same file; 3 dx, lid 5 a, zeta = 0.94, pair,
5 periods, window periods 2-5, ~22-24 min a run on one core):

| w tau | Lambda | turns/period | lateral dev. | V/(w a) | V/(Omega a) | mean s/a per period, first .. last |
|---|---|---|---|---|---|---|
| 2 | 6 | 0.17 (rocks) | 43 % | 0.076 | -- | 1.096 .. 1.104 |
| 3 | 2 | 0.75 (loses the field) | 6.5 % | 0.171 | 0.227 | 1.098 .. 1.092 |
| 3 | 4 | 0.98 | 2.4 % | **0.228** | 0.232 | 1.097 .. 1.096 |
| 4 | 2 | 1.02 | 6.0 % | **0.273** | 0.266 | 1.099 .. 1.081 |
| 4 | 3 | 1.02 | 5.3 % | 0.262 | 0.256 | 1.099 .. 1.080 |
| 5 | 2 | 1.01 | 5.3 % | 0.280 | 0.276 | 1.099 .. 1.068 |
| 6 | 2 | 1.01 | 4.9 % | **0.289** | 0.287 | 1.099 .. 1.067 |
| 9 | 2 | 0.99 | 2.2 % | **0.330** | 0.332 | 1.100, 1.084, 1.056, 1.038, 1.032 |

At Lambda = 2 the roller keeps the field from w tau = 4 up (Lambda w tau >= 8) and loses it at 3;
Lambda = 4 at w tau = 3 (Lambda w tau = 12, as at w tau = 6) keeps it; at w tau = 2 even
Lambda = 6 (Lambda w tau = 12) only rocks the moment, so w tau = 3 is this setting's low end. The drive strength moves the
slip a little (Lambda 2 -> 3 at w tau = 4: -4 %). So over w tau = 3-9, the paper's 3x span (its
20-60 Hz), V/(w a) runs 0.228 -> 0.330: inside 0.2-0.35 at every point, but rising by 1.45x where
the paper's is flat at 0.25-0.3. The rise goes with the sinking: the faster the roller, the lower
it sits (1.032 a at w tau = 9, a load factor (1.096/1.032)^25 = 4.5 on the friction). At w tau = 9
a finer sphere does not cure it: a = 4 dx (lid 3 a, 17,280 particles, 59 min) gives V/(w a) = 0.311,
lateral deviation 4.1 %, and sinks as far (mean heights 1.095, 1.092, 1.062, 1.037, 1.028 a), so
at this rotational Reynolds number (w a^2 / nu = 15) the downward force is not only the coarse
resolution of the frictionless w tau = 6 runs above. But that run had the lid at 3 a; with the lid
at 5 a as well, a = 4 dx (24,960 particles, 5,027 steps, 75-112 min a run on one core with the
other busy) gives a flat slip:

| w tau | Lambda | turns/period | lateral dev. | V/(w a) | V/(Omega a) | mean s/a per period |
|---|---|---|---|---|---|---|
| 3 | 4 | 0.96 | 1.2 % | **0.195** | 0.203 | 1.097, 1.104, 1.106, 1.108, 1.108 |
| 6 | 2 | 1.01 | 5.9 % | **0.220** | 0.218 | 1.097, 1.108, 1.105, 1.096, 1.081 |
| 9 | 2 | 1.00 | 4.2 % | **0.211** | 0.212 | 1.097, 1.109, 1.098, 1.089, 1.065 |

So at 4 dx with the lid at 5 a the slip is flat within 13 % over the 3x span, as the paper's is,
where 3 dx rises 1.45x: the rise was the coarse sphere's sinking (here the roller first lifts,
then sinks by at most 3 % of a by period 5, and the friction's load factor stays small). The level,
0.20-0.22, is below the paper's 0.25-0.3 (and 0.195 at w tau = 3 is just under the issue's 0.2):
zeta = 0.94 was fixed for the 3 dx cell with the lid at 3 a. Refitted at 4 dx (zeta = 1.24,
interpolated linearly in zeta for 0.275 at w tau = 6 between 0.94 (0.220) and a probe at 1.43
(0.309); same file, 52-63 min a run with both cores busy):

| w tau | Lambda | turns/period | lateral dev. | V/(w a) | V/(Omega a) | mean s/a per period |
|---|---|---|---|---|---|---|
| 3 | 4 | 0.97 | 2.6 % | **0.220** | 0.226 | 1.096, 1.109, 1.107, 1.108, 1.107 |
| 4 | 2 | 1.03 | 6.7 % | **0.281** | 0.272 | 1.097, 1.105, 1.101, 1.093, 1.082 |
| 6 | 2 | 1.01 | 6.0 % | **0.288** | 0.285 | 1.097, 1.100, 1.091, 1.080, 1.074 |
| 9 | 2 | 0.99 | 5.0 % | **0.275** | 0.277 | 1.096, 1.106, 1.093, 1.072, 1.049 |

Inside 0.2-0.35 at every drive and within 5 % of flat over w tau = 4-9; w tau = 3 (Lambda = 4)
sits 22-24 % lower (11 % lower with zeta = 0.94). The fitted point (w tau = 6) is 5 % above its
target. The stronger friction lets the fast roller sink further (1.049 a at w tau = 9 and still
falling), so the w tau = 9 slip is not stationary after 5 periods.
``reproduce.FIG8_DRIVES`` runs w tau = 3, 4, 6 and 9 (at the scale's resolution: 3 dx at paper
scale).

**Settled slip with the friction's load factor capped** (2026-12-22, session 20; same file, rows
with ``session`` 20). Those 5-period numbers are not settled: over 10 periods at 3 dx, zeta 0.94,
lid 5 a, heading 0 (the pair's lanes 5 a apart; at 30 deg they pass 1.33 a apart and the rollers
meet), the SPH's vertical force on the roller turns downward and keeps growing (per buoyant weight
W: -0.26 W in period 2, -1.40 W in period 10 at w tau = 6), the roller sinks, the contact load and
with it the friction grow, and V/(w a) climbs to 0.447 at w tau = 6 and 0.596 at 9 by period 9.
With ``friction_load_max = 1`` (``contact``, 3.: the friction never above its rest-load value)
the same runs settle (V/(w a) per period 1-9, roller 0; its partner agrees within 0.01):

| w tau | Lambda | V/(w a), periods 1-9 | mean 6-9 | last on previous | height / a, period 9 | turns/period |
|---|---|---|---|---|---|---|
| 3 | 4 | 0.048 0.082 0.257 0.292 0.297 0.312 0.306 0.318 0.301 | **0.309** | -5.3 % | 1.091 | 0.98 |
| 4 | 2 | 0.061 0.238 0.276 0.297 0.304 0.304 0.304 0.305 0.304 | **0.304** | -0.1 % | 1.083 | 1.01 |
| 6 | 2 | 0.052 0.194 0.248 0.273 0.285 0.291 0.294 0.293 0.297 | **0.293** | +1.3 % | 1.067 | 1.00 |
| 9 | 2 | 0.041 0.144 0.208 0.241 0.258 0.269 0.273 0.277 0.278 | **0.274** | +0.3 % | 1.036 | 1.00 |
| 9, cell 12 a long | 2 | 0.038 0.107 0.140 0.190 0.218 0.234 0.251 0.255 0.252 | **0.248** | -0.9 % | 1.051 | 1.00 |

So capped, the settled slip is inside 0.2-0.35 at every drive of the 3x span and within 13 % of
flat, falling slightly with frequency (lateral deviation below 0.6 %, 15-18 min a run). zeta was
not refitted for the cap. The roller still sinks (to 1.036 a at w tau = 9) and the downward SPH
force is still there (-2.9 W in period 7 and -3.5 W in period 10 at w tau = 9, -0.25 to -0.35 W
over periods 7-10 at 4); only its effect on the friction is cut. The periodic lane matters: the
roller follows its own images box_x = 6 a ahead, and after 10 periods the fluid in its half of the
cell moves with it at 0.116 w a on average (0.17-0.19 w a at 1-3 a above the wall, ~60 % of the
roller's speed; w tau = 3 and 4). In a cell 12 a long (images 12 a apart) that lane flow halves (0.062 w a) and the w tau = 9
slip is 9 % lower (0.248 against 0.274), so the level carries a cell-size error of that order.
A lone roller per periodic cell drags the cell's
fluid with it (the friction hands the wall's momentum to roller and fluid), so the slip is
measured on the ``pair`` cell (two rollers turned 180 deg about z, no net momentum).

**Where the downward force came from: the gap's missing pressure share** (2026-12-22, session
21; ``benchmarks/results_roller_pressure_closure_cpu.json``). No SPH fluid particle fits in the rest
gap (0.096 a, below dx), so the symmetric pair sum's response to a uniform pressure does not cancel
over the sphere: a held sphere is pushed into the wall by 1.13 / 0.53 / 0.33 a^2 per unit pressure at
2 / 3 / 4 dx (continuum: 0), the lone roller's hydrostatic buoyancy is 36-57 % of rho g V at 3 dx with
the lid at 5 a and 61-73 % at 3 a (this is why the lid's height mattered), and the fluid's mean
pressure drifts up while the roller spins (the continuity density; at w tau = 9 from 2.5 to 189 over
10 periods, to 34 at w tau = 4), which pushes it down further: -0.53 x 189 = -100 = -3.0 W against
the -3.5 W measured in period 10. Held-sphere probes (a session script: spin held at the rest gap,
8 x 4 x 4 a pair cell) agree that the vertical force is not the fluid's: at Re = 0.1 it is 1.6 mu Omega
a^2 and grows linearly in time (Stokes flow gives 0 by reversibility), and at Omega = 3 it changes
from +1.5 to -7.0 when c0 is doubled. ``rigid``'s pressure closure (``pressure_closure``) leaves each
body's response to one reference pressure out of its force; the buoyancy is then 85-87 % of rho g V
at 3 dx whatever the depth. With it, on ``reproduce.FULL_ROLLER_SETTING`` (10 periods, 3 dx, zeta
0.94, cap, heading 0, lid 5 a; period-mean in-plane speed of roller 0 over w a):

| w tau | Lambda | V/(w a), periods 1-10 | mean 6-9 | last on previous | height / a, periods 6-10 | f_hydro_z / W, periods 6-10 |
|---|---|---|---|---|---|---|
| 3 | 4 | 0.047 0.117 0.237 0.291 0.295 0.273 0.268 0.321 0.294 0.319 | **0.289** | +8.5 % | 1.099-1.108 | +0.18 ... +0.34 |
| 4 | 2 | 0.059 0.205 0.249 0.284 0.290 0.296 0.299 0.297 0.298 0.298 | **0.297** | +0.2 % | 1.096-1.105 | +0.15 ... +0.30 |
| 6 | 2 | 0.050 0.170 0.205 0.234 0.266 0.289 0.282 0.290 0.301 0.304 | **0.290** | +1.1 % | 1.091-1.103 | -0.05 ... +0.33 |
| 9 | 2 | 0.039 0.125 0.150 0.158 0.173 0.197 0.211 0.232 0.239 0.255 | **0.220** | +6.4 % | 1.111-1.121 | +0.01 ... +0.55 |

The SPH's vertical force is now upward at every drive and the roller lifts, most at the highest
drive (1.139 a in period 3 at w tau = 9, settling back to 1.112 a by period 10), as the paper
reports; the contact push is 0.4-1.1 W (4.6 W at w tau = 9 without the closure). The slip is inside
0.2-0.35 at all four drives and flat within 3 % over w tau = 3-6; at w tau = 9 it is lower and still
rising (0.255 in period 10) as the lifted roller settles back and its friction load comes back, so
that drive is not settled in 10 periods. The cap (kept in the setting) binds only below the rest
height; an uncapped w tau = 9 run matched the capped one within 0.005 over 5 periods. zeta was not
refitted.

**The drift of the mean pressure, and volume conservation** (session 22;
``benchmarks/results_roller_conserve_volume_cpu.json``). The rise of the mean pressure is the
continuity equation's failure to conserve the fluid's SPH volume sum m / rho next to the spinning
body (delta-SPH 0.1 did not change it in the held probe, particle shifting 0.5 cut it 3x).
``conserve_volume`` (``fluid.conserve_volume``) holds that volume fixed; the mean pressure then stays
near its hydrostatic start, 2.5-4.1. On the setting above (closure on), periods 6-9:

| w tau | V/(w a) without (above) | with conserve_volume | height / a, periods 6-10, with | note |
|---|---|---|---|---|
| 4 | 0.297 | **0.270** (+4.3 % last period) | 1.103-1.118 | |
| 6 | 0.290 | **0.207** (+1.6 %) | 1.133-1.184 | |
| 9 | 0.220 | **0.113**; 0.172 over periods 11-14 | 1.092-1.249 | lifts to 1.25 a in period 7, contact push 0.04 W, slows to 0.03 w a in period 9 |
| 4, + p_background 29.5 | 0.297 | **0.299** (+2.4 %) | 1.096-1.104 | |
| 9, + p_background 150 | 0.220 | **0.244** (0.270 in period 10) | 1.099-1.113 | within 0.002 w a of the run without over periods 1-4 |

The drifted pressure acted as a background pressure on the fluid's particle arrangement (with the
closure the body's force no longer sees it): a stated background pressure in its range (0.65 % of
rho0 c0^2, 29.5 at w tau = 4 and 150 at 9; the drift reached 0.4-0.8 %) with the volume held
reproduces the run without.

**The setting since session 23** (``reproduce.FULL_ROLLER_SETTING``): the closure, the volume held,
and the scene option ``background_pressure`` = 0.0065 (in units of rho0 c0^2: 16.6 / 29.5 / 66.5 /
149.6 at w tau = 3 / 4 / 6 / 9), in place of the drifting mean pressure; zeta = 0.94 not refitted
(``setting_runs`` of the JSON; w tau = 4 is the ``jaxsph reproduce fig4,fig9 --scale paper`` run):

| w tau | Lambda | V/(w a), periods 1-10 | mean 6-9 | last on previous | height / a, periods 6-10 | mean fluid pressure |
|---|---|---|---|---|---|---|
| 3 | 4 | 0.047 0.126 0.249 0.282 0.301 0.307 0.291 0.323 0.307 0.308 | **0.307** | +0.2 % | 1.101-1.105 | 19.1-19.2 |
| 4 | 2 | (reproduce run) | **0.299** | -1.8 % | 1.084-1.121 (whole run) | |
| 6 | 2 | 0.050 0.165 0.189 0.233 0.269 0.285 0.262 0.279 0.294 0.295 | **0.280** | +0.1 % | 1.098-1.110 | 69.2-69.4 |
| 9 | 2 | 0.039 0.123 0.150 0.156 0.177 0.190 0.211 0.219 0.237 0.250 | **0.214** | +5.3 % | 1.100-1.121 | 153.1-153.7 |

At w tau = 9 the run went on to 14 periods: 0.274 0.290 0.295 0.296 in periods 11-14 (mean **0.289**,
+0.2 % in the last), heights 1.092-1.104 a: the roller lifts in periods 2-5 (1.145 a, contact push
0.34 W), loses some grip, and settles back over ~10 periods. How fast it settles is sensitive: the
session-22 probe with 150 instead of 149.6 followed this run within 0.005 w a over periods 1-5 and then
settled sooner (0.244 over 6-9). 0.2-0.35 holds at all four drives over periods 6-9, within 10 % of
flat over w tau = 3-6, and the settled w tau = 9 slip (0.289) lies inside their 0.280-0.307; with the
closure alone (drifting pressure, the table above) it was 0.289 / 0.297 / 0.290 / 0.220. Holding the
volume changes nothing measurable here once the pressure level is stated, and the level no longer
depends on how long the run is. In the 36-roller ensemble (closure, volume held, the same 0.0065) the
vertical SPH force is -0.01 / +0.13 / +0.11 W over periods 1-3 (closure alone: -0.01 / +0.14 / +0.11),
heights 1.101-1.165 a, the mean pressure 9.7 throughout (closure alone: 11.9 -> 13.5).
"""

from __future__ import annotations

import math
import time

import numpy as np

from jaxsph.colloids import contact
from jaxsph.scenes import roller_cases
from jaxsph.errors import ConfigError
from jaxsph.sph.timestep import choose_dt, colloid_time_step_limits
from jaxsph.validation.colloids import advance_recorded
from jaxsph.validation.common import build as _build
from jaxsph.validation.common import result as _result


def roller_dt(sc, drive, user_dt=None):
    """Stable coupled step for a roller scene (speed bound w a), or the user's if within it."""
    a = float(np.max(np.asarray(sc.bodies.radius)))
    lim = colloid_time_step_limits(sc.state, sc.params, sc.static, sc.bodies, sc.ext, speed=drive["omega"] * a)
    return choose_dt(lim, user_dt, forcible=False), lim


def run_roller(sc, n_steps, dt, chunk=500, index=0):
    """Advance; return the final state and per-step (t, R, Omega, orientation) as float64 arrays,
    of colloid ``index`` (None: all colloids, an extra axis after time)."""
    sl = slice(None) if index is None else index
    rec = lambda cs: (cs.sim.t, cs.colloids.R[sl], cs.colloids.omega[sl], cs.colloids.orient[sl])
    return advance_recorded(sc, dt, max(1, int(n_steps)), rec, chunk)


def initial_hydro_force(sc):
    """(nc, D) hydrodynamic (SPH) force on each colloid of a coupled scene at its start: one step of
    dt = 1e-6 s, so the flow has not moved (used for the buoyancy and uniform-pressure checks of
    ``rigid``'s pressure closure)."""
    _, (F,) = advance_recorded(sc, 1e-6, 1, lambda cs: (cs.colloids.f_hydro,))
    return np.asarray(F[-1])


def unwrap_track(R, box):
    """A recorded centre track (n, 3) made continuous across the periodic x and y of ``box``
    (the minimum-image step between frames; frames must be closer than half a box apart)."""
    R = np.array(R, np.float64)
    R[1:, :2] = R[0, :2] + np.cumsum(_min_image_xy(np.diff(R[:, :2], axis=0), box), axis=0)
    return R


def _min_image_xy(d, box):
    """In-plane separations d (..., 2) folded to the nearest periodic image of ``box``'s x and y."""
    L = np.asarray(box, np.float64)[:2]
    return d - L * np.round(d / L)


def _whole_periods(t, period):
    """Boolean masks of the samples in each whole period (k period, (k + 1) period]."""
    n_per = int(math.floor(t[-1] / period + 1e-9))
    return [(t > k * period) & (t <= (k + 1) * period) for k in range(n_per)]


def pair_closest_approach(t, R0, R1, *, period, radius, box):
    """Per whole period, the smallest centre distance / radius of the two rollers of a pair cell
    (minimum image across the periodic x and y of ``box``). Below 2 the spheres overlap; much
    above 2 and the pair still interacts through the fluid, so a lone-roller slip read where this
    is small is not a lone roller's."""
    d = np.asarray(R0, np.float64) - np.asarray(R1, np.float64)
    d[:, :2] = _min_image_xy(d[:, :2], box)
    dist = np.linalg.norm(d, axis=1) / radius
    return [float(dist[m].min()) for m in _whole_periods(t, period)]


def analyse_roller(t, R, omega, R0, *, period, radius, z_wall, s_rest, heading_deg, skip_periods=1, box=None):
    """Straightness, turns per period, slip factors and heights from a recorded roller track
    (unwrapped across the periodic box first when ``box`` is given)."""
    if box is not None:
        R = unwrap_track(R, box)
    w = 2 * math.pi / period
    p = R[:, :2] - R0[:2]
    chord = p[-1]
    dist = float(np.linalg.norm(chord))
    u = chord / max(dist, 1e-300)
    lateral = p - (p @ u)[:, None] * u
    deviation = float(np.max(np.linalg.norm(lateral, axis=1))) / max(dist, 1e-300)
    win = t >= skip_periods * period
    tw = t[win]
    om_mean = omega[win].mean(0)
    om_abs = float(np.linalg.norm(om_mean))
    V = (R[win][-1, :2] - R[win][0, :2]) / max(tw[-1] - tw[0], 1e-300)
    v_abs = float(np.linalg.norm(V))
    roll_dir = np.cross(om_mean, [0.0, 0.0, 1.0])[:2]  # no-slip rolling direction, a Omega x z
    cos_roll = float(V @ roll_dir / max(v_abs * np.linalg.norm(roll_dir), 1e-300))
    h = math.radians(heading_deg)
    heading_err = math.degrees(math.acos(min(1.0, abs(float(u @ [math.cos(h), math.sin(h)])))))
    s = (R[:, 2] - z_wall) / radius
    s_per = [float(s[m].mean()) for m in _whole_periods(t, period)]
    n_per = len(s_per)
    ends = [int(np.searchsorted(t, k * period - 1e-9 * period)) for k in range(n_per + 1)]
    v_per = [float(np.linalg.norm(R[j, :2] - R[i, :2]) / max(t[j] - t[i], 1e-300) / (w * radius))
             for i, j in zip(ends[:-1], [min(e, len(t) - 1) for e in ends[1:]])]
    # is the slip still drifting? the last whole period's speed against the one before it
    drift = (v_per[-1] - v_per[-2]) / max(v_per[-2], 1e-300) if n_per - skip_periods >= 2 else None
    return dict(lateral_deviation=deviation, distance=dist, turns_per_period=om_abs / w,
                slip_factor=v_abs / max(om_abs * radius, 1e-300), speed_over_w_a=v_abs / (w * radius),
                speed=v_abs, omega_mean=om_mean.tolist(), direction_cos_vs_no_slip_rolling=cos_roll,
                heading_error_deg=heading_err, height_rest_over_a=s_rest / radius,
                height_mean_over_a_per_period=s_per, speed_over_w_a_per_period=v_per, speed_change_last_period=drift,
                height_max_over_a=float(s.max()),
                height_min_over_a=float(s.min()), window_periods=[skip_periods, n_per])


def single_roller(**overrides):
    sc, a, opts = _build(roller_cases.single_roller, overrides, {"n_periods": 3.0, "dt": None, "skip_periods": 1})
    n_per, skip = opts["n_periods"], opts["skip_periods"]
    if not (isinstance(skip, int) and skip >= 0 and math.isfinite(float(n_per)) and float(n_per) > skip):
        raise ConfigError(f"single_roller: n_periods = {n_per!r}, skip_periods = {skip!r}; need an integer "
                          "skip_periods >= 0 and a finite n_periods > skip_periods")
    drv = roller_cases.drive_parameters(density_ratio=a["density_ratio"], lam=a["lam"], omega_tau=a["omega_tau"],
                                        b0=a["b0"], nu=a["nu"])
    dt, lim = roller_dt(sc, drv, opts["dt"])
    period = 1.0 / drv["freq"]
    n = int(math.ceil(float(opts["n_periods"]) * period / dt))
    t0 = time.perf_counter()
    cs, (t, R, om, _) = run_roller(sc, n, dt, index=None)
    z_wall = float(sc.ext.wall.z)
    per = [analyse_roller(t, R[:, k], om[:, k], np.asarray(sc.state.colloids.R[k], np.float64), period=period,
                          radius=1.0, z_wall=z_wall, s_rest=float(sc.state.colloids.R[k, 2]) - z_wall,
                          heading_deg=a["heading"] + 180.0 * k, skip_periods=int(opts["skip_periods"]),
                          box=sc.static.box) for k in range(R.shape[1])]
    res = per[0]
    rolls = all(0.9 <= r["turns_per_period"] <= 1.1 and r["distance"] >= 0.25
                and r["direction_cos_vs_no_slip_rolling"] >= 0.9 for r in per)
    extra = {}
    if a["pair"]:  # the mirror pair (scene option): both rollers' numbers, and the scored ones at their worst
        res = {**res, "lateral_deviation": max(r["lateral_deviation"] for r in per)}
        extra = dict(pair_slip_factor=[r["slip_factor"] for r in per],
                     pair_speed_over_w_a=[r["speed_over_w_a"] for r in per],
                     pair_closest_approach_over_a_per_period=pair_closest_approach(
                         t, R[:, 0], R[:, 1], period=period, radius=1.0, box=sc.static.box))
    from jaxsph.sph import state as S

    fluid = np.asarray(cs.sim.particles.kind) == S.FLUID
    u_f = np.asarray(cs.sim.particles.v, np.float64)[fluid].mean(0)
    out = _result("single_roller", "max lateral deviation from the start-end chord / chord length",
                  res["lateral_deviation"], 0.05, rolls=bool(rolls), **res, **extra, wall_friction=a["wall_friction"],
                  pair=bool(a["pair"]), fluid_mean_speed_over_w_a=float(np.hypot(u_f[0], u_f[1]) * period / (2 * math.pi)),
                  lam=a["lam"], omega_tau=a["omega_tau"],
                  freq=drv["freq"], moment=drv["moment"], tau=drv["tau"], n_radius=a["n_radius"],
                  n_particles=sc.static.n, steps=n, dt=dt, steps_per_period=period / dt,
                  dt_limits={k: float(v) for k, v in lim.items()}, wall_s=time.perf_counter() - t0)
    out["passed"] = bool(out["passed"] and rolls)
    return out


def wall_rolling_reference(gap, drive="spin", friction=0.0):
    """Stokes-theory values at delta / a = gap (``contact.stokes_wall_resistance``, exact tabulation):
    spin -> (U / (Omega a), T / (8 pi mu a^3 Omega)) of the force-free spinning sphere,
    spin_held -> (F / (6 pi mu a^2 Omega), T / (8 pi mu a^3 Omega)), translate -> (F / (6 pi mu a U),
    T / (6 pi mu a^2 U)); forces and torques as magnitudes of the resistance. friction: zeta of the
    contact friction (``contact`` docstring, 3.), which adds zeta to f_tt and f_tr (per 6 pi mu a)
    and 3/4 zeta to f_rr (per 8 pi mu a^3)."""
    tt, tr, rr, _ = contact.stokes_wall_resistance(gap)
    tt, tr, rr = tt + friction, tr + friction, rr + 0.75 * friction
    if drive == "spin":
        return tr / tt, rr - 0.75 * tr * tr / tt
    if drive == "spin_held":
        return tr, rr
    return tt, tr


def _wall_rolling_run(sc, om, mu, drive, t_end, avg):
    """One fixed-gap run: (time-mean of the scored quantity, of the second one, drift) over the window."""
    lim = colloid_time_step_limits(sc.state, sc.params, sc.static, sc.bodies, sc.ext, speed=om)
    dt = lim["dt"]
    n = int(math.ceil(float(t_end) / dt))
    rec = lambda cs: (cs.sim.t, cs.colloids.V, cs.colloids.force, cs.colloids.torque)
    _, (t, V, F, T) = advance_recorded(sc, dt, n, rec, 500)
    # a mirror pair (scene option ``pair``) is driven in opposite senses: fold the second onto the first
    sgn = np.sign(np.asarray(sc.state.colloids.omega[:, 1] if drive != "translate" else sc.state.colloids.V[:, 0]))
    V, F, T = (np.mean(x * sgn[None, :, None], axis=1) for x in (V, F, T))
    win = t >= (1.0 - avg) * t[-1]
    half = win & (t < (1.0 - avg / 2) * t[-1])  # drift check: first vs second half of the window
    if drive == "spin":  # U / (Omega a), T / (8 pi mu a^3 Omega); a = 1
        meas, meas2 = V[:, 0] / om, -T[:, 1] / (8 * math.pi * mu * om)
    elif drive == "spin_held":
        meas, meas2 = F[:, 0] / (6 * math.pi * mu * om), -T[:, 1] / (8 * math.pi * mu * om)
    else:
        meas, meas2 = -F[:, 0] / (6 * math.pi * mu * om), T[:, 1] / (6 * math.pi * mu * om)
    m1 = float(meas[win].mean())
    drift = abs(float(meas[half].mean()) - float(meas[win & ~half].mean())) / max(abs(m1), 1e-300)
    return m1, float(meas2[win].mean()), drift, n, dt


WALL_ROLLING_NAMES = {"spin": ("U_over_omega_a", "torque_over_8pi_mu_a3_omega"),
                      "spin_held": ("force_over_6pi_mu_a2_omega", "torque_over_8pi_mu_a3_omega"),
                      "translate": ("force_over_6pi_mu_a_U", "torque_over_6pi_mu_a2_U")}


def wall_rolling(**overrides):
    """Fixed-gap sphere (``scenes.roller_cases.wall_rolling``) against the exact Stokes resistance.
    The result depends on where the member sphere sits on the particle lattice (the gap holds
    a few particles at most); ``phases`` = n > 1 averages n runs with the centre shifted by k/n dx
    along x and y (``shift``) and returns the per-phase values."""
    own = {"t_end": 4.0, "average": 0.3, "phases": 1}
    sc0, a, opts = _build(roller_cases.wall_rolling, overrides, own)
    t_end, avg, phases = opts["t_end"], opts["average"], opts["phases"]
    if not (isinstance(t_end, (int, float)) and math.isfinite(t_end) and t_end > 0 and 0 < avg <= 1
            and isinstance(phases, int) and phases >= 1):
        raise ConfigError(f"wall_rolling: t_end = {t_end!r}, average = {avg!r}, phases = {phases!r}; need "
                          "t_end > 0 (in a^2 / nu), 0 < average <= 1 (the final fraction of the run averaged) "
                          "and an integer phases >= 1 (lattice offsets averaged)")
    om, gap, drive = a["omega"], a["gap"], a["drive"]
    mu = 1.0 * a["nu"]
    scene_kw = {k: v for k, v in overrides.items() if k not in own}
    t0 = time.perf_counter()
    runs = []
    for k in range(phases):
        shift = (a["shift"] + k / phases) % 1.0
        sc = sc0 if k == 0 else roller_cases.wall_rolling(**{**scene_kw, "shift": shift})
        runs.append((shift,) + _wall_rolling_run(sc, om, mu, drive, t_end, avg))
    ref = wall_rolling_reference(gap, drive, a["wall_friction"])
    names = WALL_ROLLING_NAMES[drive]
    m1 = float(np.mean([r[1] for r in runs]))
    m2 = float(np.mean([r[2] for r in runs]))
    return _result("wall_rolling", f"|{names[0]} / Stokes - 1| (mean over the last {avg:g} of each run and "
                   f"over {phases} lattice phases)", abs(m1 / ref[0] - 1.0), 0.10, drive=drive, gap=gap,
                   lubrication=a["lubrication"], wall_friction=a["wall_friction"],
                   **{names[0]: m1, names[0] + "_stokes": ref[0], names[1]: m2, names[1] + "_stokes": ref[1],
                      "per_phase": [dict(shift=r[0], **{names[0]: r[1], names[1]: r[2]}, window_drift=r[3])
                                    for r in runs]},
                   reynolds=om / a["nu"], n_radius=a["n_radius"], n_particles=sc0.static.n, steps=runs[0][4],
                   dt=runs[0][5], t_end=float(t_end), wall_s=time.perf_counter() - t0)


CASES = {"single_roller": single_roller, "wall_rolling": wall_rolling}
