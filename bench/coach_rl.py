"""Experiment (issue 13): Table 6.1's comparison, the episodes to convergence of CCRL against
MFRL on ``train-coach``; the protocol and the output are :mod:`pgm_snake.rl.experiment`'s
(``pgm-snake reproduce table-6.1`` runs the same).

    python bench/coach_rl.py [--seeds 10] [--jobs 2] [--modulation 1] [--methods mfrl,ccrl] [--observe-coach] [--update stable]
        [--imitation W [--imitate all] [--imitation-batch N] [--label-deadband D]] [--reward progress] [--joints N | --sizes 5,11]
        [--state-frame body] [--out docs/results]

``--update stable`` trains every method with the lower-variance A2C update of
:data:`pgm_snake.rl.experiment.UPDATES` (16 steps per update, GAE lambda 0.95, normalised
advantages), written to ``coach-rl-convergence[-kK]-stable.md``. Protocol of that comparison,
fixed before it ran: 10 training seeds of MFRL and CCRL (k = 1) with each update, under the
same convergence criterion and budget as Table 6.1; the question is whether the lower-variance
update makes the checks steadier (more seeds converged) and whether CCRL then converges in
fewer episodes than MFRL. Both updates run in one session, on one machine.
After the run (2026-12-20, MuJoCo 4.2.0): it does neither. CCRL 7/10 converged, median 180,
against 9/10 and 170 with SB3's defaults; MFRL 7/10 and 100 against 10/10 and 45
(``docs/results/coach-rl-convergence-stable.md``, ``coach-rl-convergence-sb3-rerun.md``).

``--observe-coach`` gives CCRL's agent the coach's presence in its state
(:class:`pgm_snake.rl.coach.CoachWrapper`), written to ``coach-rl-convergence[-kK]-observed.md``.

``--imitation W`` trains CCRL with an imitation term on the coach's realised actions
(``TrainConfig.imitation``), written to ``coach-rl-convergence-imitationW.md``. Protocol of that
comparison, fixed before it ran (2026-12-20): CCRL with ``imitation = 1`` (chosen a priori: the
imitation loss then has the scale of A2C's policy loss; not tuned), k = 1, the alternation, SB3's
update, 10 training seeds on train-coach under Table 6.1's criterion and budget, beside MFRL's 10
seeds of the same session's code (read back from ``--runs`` where they are there). The question:
does CCRL then converge in at most half MFRL's median episodes with at least 9 of 10 seeds?

``--imitation W --imitate all`` labels the uncoached episodes too (DAgger, Ross et al., 2011):
the coach watches the agent's own episodes, its belief moved to the executed shape before each
step, and the imitation term learns what it would have done there (``TrainConfig.imitate``),
written to ``coach-rl-convergence[-links]-imitationW-dagger.md``. Protocol, fixed before it ran
(2026-12-20): CCRL with ``imitation = 1`` (the same a-priori weight as above), ``imitate =
"all"``, k = 1, the alternation, SB3's update, 10 training seeds on train-coach under Table 6.1's
criterion and budget, beside the same MFRL runs; then DCRL (``--methods dcrl``) the same way,
beside Table 7.1's. Before it ran, a probe on the 10 evaluation seeds only checked that the
labels make sense: a snake that takes at each step the watching coach's label of the step before
reached the target from 9 of 10. The questions: does CCRL converge in at most half MFRL's
median episodes with at least 9 of 10 seeds, and does DCRL converge in no more than CCRL's?
After the run (MuJoCo 4.2.0): DCRL 10/10 converged, median 25 [10, 50]
(``coach-rl-convergence-links-imitation1-dagger.md``), where it had converged in none of 10
without the labels. CCRL 5/10 converged, median 50, against MFRL's 10/10 and 45. At
the first check (episode 10) four seeds' uncoached policies already reached the target from
10 of 10, and lost it afterwards: the A2C steps undo what the imitation taught.
One follow-up, its protocol fixed after that result and before it ran: the same with
``imitation = 10``. SB3's A2C steps with RMSprop, which divides each step by a running average
of the squared gradients; that average is shared by the A2C and the imitation steps, so a larger
weight makes the imitation gradients set it and shrinks the A2C steps beside them, without
changing the imitation step's own size much. 10 is the one value tried. After the run: 1/10
converged (at 280), so a stronger imitation makes it worse, not steadier
(``coach-rl-convergence-imitation10-dagger.md``; ``bench/coach_agreement.py`` measures how far the
trained policies act as the coach would).

``--imitation-batch N`` fits each imitation step to N steps drawn uniformly from every step
labelled so far in the run (``TrainConfig.imitation_batch``; DAgger's aggregated dataset, Ross
et al., 2011, whose policies are trained on the union of all the labelled data, not on the last
rollout's), written to ``coach-rl-convergence-imitationW-dagger-aggregateN.md``. Protocol, fixed
before it ran (2026-12-21, session 20, after the DAgger runs above had been seen): CCRL with
the DAgger labels (``imitation = 1``, ``imitate = "all"``) and ``N = 64`` (chosen a priori:
about the labelled steps of 13 rollouts; not tuned), k = 1, the alternation, SB3's update, 10
training seeds on train-coach under Table 6.1's criterion and budget, beside MFRL's 10 runs
read back from ``runs/coach-rl-session12``. The reason: with the rollout's own five labels, four
seeds' uncoached policies reached the target from 10 of 10 at the first check and lost it; an
imitation target that does not move with each rollout may hold what it taught. The question:
does CCRL converge in at most half MFRL's median episodes (45, so at most 22.5) with at least 9
of 10 seeds? If the session's time allows: DCRL the same way (its goal: no more episodes than
CCRL), then the final CCRL policies uncoached on peg-array for evaluation seeds 0-3 beside
MFRL's (``routing_experiment``).
After the run (MuJoCo 4.2.0; ``coach-rl-convergence-imitation1-dagger-aggregate64.md``): CCRL
converged in 1 of 10 runs (at 10 episodes), MFRL (read back) in 10 of 10, median 45. Three runs
reached 8-10 of 10 at their first check; afterwards the checks of every unconverged run hover at
0-9, mostly 2-7, rather than jumping between 0 and 10. The aggregate holds the policy to what the
labels say as a function of the agent's state, and that is little: fitted on one run's 26,210
labels (seed 1, ``bench/coach_labels.py --run``), the actor's network predicts the held-out
episodes' offset labels in 69 % of the steps, the constant "keep" in 66 %, and 72 % with the
gait's phase (``coach-labels-ccrl-k1-imitation1-dagger-aggregate64-seed1.md``).
DCRL the same way (``coach-rl-convergence-links-imitation1-dagger-aggregate64.md``): 10/10
converged, median 10 [10, 10] episodes (one run at 20), 0.5 min per run: 0.22 times MFRL's 45.
Its per-link labels are largely a function of the link agent's state: 95 % of one run's held-out
amplitude labels predicted against the most common label's 70 %, 59 % of the offset labels against
51 % (``coach-labels-dcrl-k1-imitation1-dagger-aggregate64-seed3.md``). On peg-array, 40 runs each
(the DCRL rows were added to the protocol's routing step after its convergence had been seen):
CCRL 48 % success, 10.1 s, 7.0 collisions (``table-6.2-dagger-aggregate64.md``); DCRL 92 %, 6.9 s,
6.4 (``table-7.2-dagger-aggregate64.md``); MFRL 98 %, 14.5 s, 5.3. DCRL routes in 0.48 times
MFRL's time and collides 1.2 times as often.
Then, its protocol written before it ran (2026-12-21, session 20): Fig. 7.7's episodes side and
Table 7.2 at the thesis's 10 links with the aggregated dataset. DCRL with ``imitation = 1``,
``imitate = "all"``, ``imitation_batch = 64``, k = 1, 10 training seeds at 5 joints (6 links) and
at 11 joints (12 links) (``--sizes 5,11 --methods dcrl``), Table 7.1's criterion and budget; the
ratio of the median episodes at 12 links to that at 6 (the goal: at most 2.5). Then the same at 9
joints (10 links) beside MFRL's runs of ``table-7.2-10-links.md`` read back, and each final policy
uncoached on peg-array at 9 joints for evaluation seeds 0-3
(``routing_experiment((("dcrl", 1.0), ("mfrl", 1.0)), joints=9, name="table-7.2-10-links-aggregate64", ...)``).
After the run (MuJoCo 4.2.0; ``fig-7.7-episodes-imitation1-dagger-aggregate64.md``): 10/10 at
both sizes, median 10 [10, 10] at 6 links and 15 [10, 20] at 12, a ratio of 1.50.
At 10 links (``coach-rl-convergence-links-imitation1-dagger-aggregate64-joints9.md``,
``table-7.2-10-links-aggregate64.md``): DCRL 10/10, median 10 [10, 10] (one run at 70); MFRL
(read back) 10/10, 30; on peg-array DCRL 100 % success, 8.3 s, 9.6 collisions, MFRL 95 %, 12.1 s,
6.2.

``--label-deadband D`` labels each coach's step with the direction of its change of the shape,
keep only within D rad (``TrainConfig.label_deadband``), where the protocol's labels round the
change to the nearest action (keep within half an increment, 0.025 rad), written to
``coach-rl-convergence-...-directionD.md``. Protocol, fixed before it ran (2026-12-21, session 20,
after ``bench/coach_labels.py --deadband 0.0025`` had been seen: a snake following those labels
reaches the target in 37 of 40 episodes, against 29 of 40 with the rounded ones, and the actor's
network predicts 86 % and 74 % of the held-out amplitude and offset labels, against 40 % and 45 %
for the most common label; an exploratory probe before it had also tried 0.01): CCRL with the
DAgger labels (``imitation = 1``, ``imitate = "all"``), the aggregated dataset (``imitation_batch =
64``) and D = 0.0025 rad (a twentieth of the increment, the probe's value; not tuned on any
training run), k = 1, the alternation, SB3's update, 10 training seeds on train-coach under Table
6.1's criterion and budget, beside MFRL's 10 runs read back from ``runs/coach-rl-session12``.
The questions: does CCRL converge in at most half MFRL's median episodes (at most 22.5) with at
least 9 of 10 seeds, and do its final policies, uncoached on peg-array for evaluation seeds 0-3
(``routing_experiment``, beside MFRL's), route in at most 0.6 times and collide at most 0.5 times
MFRL's? Then, if the session's time allows, the same without the aggregate (the rollout's own
labels) to tell the two changes apart.
After the run (MuJoCo 4.2.0; ``coach-rl-convergence-imitation1-dagger-aggregate64-direction0.0025.md``):
CCRL converged in 10 of 10 runs, median 10 [10, 20] episodes (six at 10, three at 20, one at 40),
1.2 min per run; MFRL (read back) 10/10, median 45 [22, 105]. CCRL needs 0.22 times MFRL's median:
the convergence goal is met. Then, written before they ran: the same without the aggregate
(``--label-deadband 0.0025`` alone with ``--imitation 1 --imitate all``), and DCRL with the
direction labels and the aggregate (the goal compares DCRL with CCRL: DCRL in CCRL's setting).
After the run: without the aggregate CCRL converged in 10 of 10 runs too, median 10 [10, 20], 0.6
min per run (``coach-rl-convergence-imitation1-dagger-direction0.0025.md``): the direction labels
are the change that matters.
DCRL with the direction labels and the aggregate
(``coach-rl-convergence-links-imitation1-dagger-aggregate64-direction0.0025.md``): 10/10, median
10 [10, 10] episodes, 0.6 min per run: no more than CCRL's 10 [10, 20] in the same setting.
Then, written before it ran (2026-12-21, session 20): CCRL with the direction labels (DAgger,
``imitation = 1``, ``imitation_batch = 64``, ``label_deadband = 0.0025``) at Fig. 7.7's sizes, 5 and
11 joints (6 and 12 links), and at the thesis's 10 links (9 joints), 10 seeds each, Table 7.1's
criterion and budget, beside DCRL's rows of the aggregated dataset read back (at 6 and 12 links with
the rounded labels, the rows above). The question is Fig. 7.7's: does CCRL fall behind DCRL as the
links grow? At 10 links, each final policy uncoached on peg-array for evaluation seeds 0-3 beside
MFRL's (``table-7.2-10-links-ccrl-direction0.0025``).
After the run (sessions 20-21, MuJoCo 4.2.0): at 6 links 2 of 10 converged (at 110 and 240),
every check from the first on between 1 and 10 successes, mostly 4-8
(``coach-rl-convergence-imitation1-dagger-aggregate64-direction0.0025-joints5.md``); at 10 links
10 of 10, median 15 [10, 20], 0.8 min per run (``...-joints9.md``); on peg-array at 10 links
90 % success, 12.1 s, 21.8 collisions, against MFRL's 95 %, 12.1 s and 6.2 (MFRL retrained in the
same run; ``table-7.2-10-links-ccrl-direction0.0025.md``). The session's machine was restarted
mid-way and its runs lost; the runs were started again from seed 0. At 12 links (run after): 10 of 10,
median 25 [10, 30], 1.2 min per run (``...-joints11.md``; DCRL 15 [10, 20]).

``--keep-going`` trains every run the whole budget (``keep_going``, tag ``-wholebudget``), where the
protocol stops a run at convergence, so that its final policy has had about 30 episodes if it
converged at the first check; ``--routing`` then runs each method's final policies uncoached on
peg-array (evaluation seeds 0-3, ``routing_experiment``) into ``table-6.2[TAGS].md``. Protocol,
fixed before it ran (2026-12-21, session 21, after the direction-label policies stopped at
convergence had routed in 0.95 times MFRL's time with 4.5 times its collisions): MFRL and CCRL
with the direction labels (DAgger, ``imitation = 1``, ``imitation_batch = 64``, ``label_deadband =
0.0025``), k = 1, the alternation, SB3's update, 10 training seeds on train-coach, each trained all
300 episodes, then routed on peg-array. The questions: at equal training, does CCRL route in at
most 0.6 times and collide at most 0.5 times MFRL's (Table 6.2's goal), and do its collisions
fall from those of its policies stopped at convergence (24.1 per run) towards its coach's alone
(8.6)? Reading, fixed first: with the coach alone at 1.6 times MFRL's collisions the 0.5 goal is
not expected; convergence is still read off the checks of the whole run (the first of three
passing checks in a row), so a seed may count as converged and end worse.
After the run (MuJoCo 4.2.0; ``coach-rl-convergence-imitation1-dagger-aggregate64-direction0.0025-wholebudget.md``,
``table-6.2-imitation1-dagger-aggregate64-direction0.0025-wholebudget.md``): convergence as in the
stopped runs (CCRL 10/10, median 10 [10, 20]; MFRL 10/10, 45 [22, 105]); after converging every
CCRL run's checks stay at 9-10 of 10, MFRL's swing between 0 and 10. On peg-array CCRL 90 %,
12.8 s, 16.4 collisions per run (24.1 when stopped at convergence), MFRL 100 %, 14.0 s, 6.5
(5.3): 0.91 times the time and 2.5 times the collisions. Neither goal is met; the collisions fall
with training but stay above the coach's own 8.6.

``--imitation-until convergence`` (with ``--keep-going``; ``TrainConfig.imitation_until``, tag
``-imitateuntilconvergence``) stops the imitation term at the check that completes a run's
convergence streak; A2C trains on alone, the coach's alternation unchanged. Protocol, fixed before
it ran (2026-12-21, session 21, after the equal-training comparison above): CCRL with the
direction labels and the aggregate as above, k = 1, 10 training seeds, all 300 episodes, the
imitation term stopped at convergence; on peg-array beside the same MFRL runs (read back). The
question: do the policies collide less when, after learning to reach the target from their
coach, they learn from the reward alone (whose collision term MFRL's policies learn from)? The
goals are Table 6.2's (0.6x the routing time, 0.5x the collisions); the comparison that matters
is with the 16.4 collisions per run of the policies that imitated to the end.
After the run (MuJoCo 4.2.0; ``...-wholebudget-imitateuntilconvergence.md``): convergence as before
(10/10, median 10 [10, 20]), then in 9 of 10 runs the check after the streak falls to 0-1 of 10 (in the tenth three checks later) and
the checks swing between 0 and 10 to the end, as MFRL's do. On peg-array 55 % success, 19.0 s,
8.7 collisions per run (10.5 in the successful runs), against 90 %, 12.8 s and 16.4 imitating to
the end, and MFRL's 100 %, 14.0 s and 6.5: A2C alone undoes what the imitation taught, and
neither goal is met.

Table 7.2 at 10 links with DCRL on the direction labels (``--methods mfrl,dcrl --imitation 1
--imitate all --imitation-batch 64 --label-deadband 0.0025 --joints 9 --routing``; with a per-link
method among ``--methods`` the routing file is ``table-7.2[TAGS].md``). Protocol, fixed before it
ran (2026-12-21, session 22): DCRL with the direction labels and the aggregate, k = 1, 10 training
seeds on train-coach at 9 joints, Table 7.1's criterion and budget (stopped at convergence),
beside MFRL's 10 runs at 9 joints read back from ``runs/coach-rl-session12`` (the runs of
``table-7.2-10-links-ccrl-direction0.0025.md``); then each method's final policies uncoached on
peg-array at 9 joints for evaluation seeds 0-3. Session 20 ran DCRL's training in this setting
(median 10 episodes) and lost the runs before routing them; they are trained again from seed 0.
The questions are Table 7.2's: does DCRL route faster and collide less than MFRL at 10 links (the
thesis: 25.7 s and 4 against 64.0 s and 23), and less than CCRL in the same setting (90 %, 12.1 s,
21.8 collisions)?
After the run (MuJoCo 4.2.0; ``coach-rl-convergence-links-imitation1-dagger-aggregate64-direction0.0025-joints9.md``,
``table-7.2-imitation1-dagger-aggregate64-direction0.0025-joints9.md``): DCRL 10/10 converged,
median 10 [10, 10] (one run at 50), 0.5 min per run; MFRL (read back) 10/10, 30 [20, 88]. On
peg-array DCRL 85 % success, 7.6 s, 10.4 collisions per run (7.2 in the successful runs), MFRL
95 %, 12.1 s, 6.2 (3.9): 0.63 times the routing time and 1.7 times the collisions. Against CCRL
in the same setting (90 %, 12.1 s, 21.8) DCRL routes in 0.63 times the time with half the
collisions, the thesis's ordering (DCRL 25.7 s and 4, CCRL 24.1 s and 10); against MFRL it
collides more, where the thesis's MFRL collides most (23).

The commanded amplitude (the routing rows record each run's mean commanded amplitude since
2026-12-21, session 22; ``bench/policy_amplitude.py`` reads them). Protocol, written before any
amplitude was looked at: the whole-budget policies of MFRL and CCRL (direction labels, aggregate)
and CCRL's policies with the imitation term stopped at convergence are routed again on peg-array
(``--keep-going --routing``, and ``--imitation-until convergence``; the same 40 runs each, whose
other figures must come out as before). The questions: do CCRL's policies keep the wave wider than
MFRL's, and do the policies' collisions grow with the amplitude they command (Spearman's rank
correlation over the policies, each policy's four runs averaged)? If both hold, CCRL's collision
gap is its coach's wide wave (the filters do not narrow it, ``docs/interaction.md``), learned by
imitation.
After the run (MuJoCo 4.2.0; ``table-6.2-...-wholebudget.md``, ``...-imitateuntilconvergence.md``;
every other figure came out as before): neither holds. MFRL's policies keep the wave the widest,
0.76 rad on average (quartiles of the policies 0.80 and 0.80: the cap), CCRL's 0.57 [0.56, 0.59],
the coach's own range; within either method a policy's collisions do not follow its amplitude
(rank correlations +0.09 and -0.11, p 0.8). With the imitation term stopped at convergence
CCRL's policies go to the cap too (0.79) and collide less (8.7). So the collision gap is not the
wave's width; the wide wave is what A2C finds on this reward.

The better coach on the direction labels (``--coach-settings defaults --imitation 1 --imitate all
--imitation-batch 64 --label-deadband 0.0025 --keep-going --routing``). First a probe,
``bench/policy_obstacle_response.py``, on the whole-budget policies: asked at 4,000 drawn states
near an obstacle, MFRL's policies change their offset action when the obstacle's bearing is
mirrored in 46 % of the states, CCRL's in 28 % (in 54 % once the imitation term stopped at
convergence): CCRL's policies steer less by the obstacle's side than MFRL's. Their coach, at the
plain settings, barely weighs the obstacles (its repulsion spread a 90th percentile of 0.0004
nats, ``docs/interaction.md``), so its labels teach little avoidance. Protocol, fixed after the
probe and before the run (2026-12-21, session 22): CCRL with the coach at the toolkit's interaction
defaults (alone on peg-array 5.8 collisions per run against the plain coach's 8.6), the direction
labels and the aggregate, k = 1, the alternation, SB3's update, 10 training seeds on train-coach,
each trained all 300 episodes, beside MFRL's whole-budget runs read back; then the final policies
on peg-array, evaluation seeds 0-3, and the probe on them. The earlier runs with that coach used
the rounded labels, which fail with the plain coach too. The questions: does CCRL still converge
in at most half MFRL's median (22.5) with at least 9 of 10 seeds, do its policies collide less
than the plain coach's (16.4 per run) and route in at most 0.6x and collide at most 0.5x MFRL's
(14.0 s, 6.5), and do they answer the obstacle's side more (above 28 %)?
After the run (MuJoCo 4.2.0; ``coach-rl-convergence-imitation1-dagger-aggregate64-direction0.0025-coachdefaults-wholebudget.md``,
``table-6.2-imitation1-dagger-aggregate64-direction0.0025-coachdefaults-wholebudget.md``): CCRL
converged in 10 of 10 runs, median 10 [10, 10] (one at 20), 3.0 min per run of 300 episodes, every
check after the streak at 9-10 of 10. On peg-array 98 % success, 9.0 s [7.7, 11.5], 12.3
collisions per run (11.4 in the successful runs), against the plain coach's policies' 90 %,
12.8 s, 16.4 and MFRL's 100 %, 14.0 s, 6.5: 0.64 times MFRL's routing time and 1.9 times its
collisions. The convergence goal is met; the routing goals are not (0.6x and 0.5x). The probe's
expectation does not hold: these policies answer the obstacle's side in 7 % of the states (the
plain coach's: 28 %), and they command 0.52 rad; within the setting a policy's collisions fall as
its amplitude grows (rank correlation -0.76, p 0.011).

DCRL on the direction labels at the ACM-R5's 9 links, routed (session 20 trained it, median 10
episodes, and lost the runs before routing them), and the same with the coaches at the interaction
defaults. Protocol, written before they ran (2026-12-21, session 22): DCRL with the direction labels
and the aggregate, k = 1, 10 training seeds on train-coach under Table 7.1's criterion and budget
(stopped at convergence), beside MFRL's 10 runs of the protocol (trained again where ``--runs``
lacks them); then the same DCRL with ``--coach-settings defaults`` beside the same MFRL runs; each
setting's final policies uncoached on peg-array for evaluation seeds 0-3 (``--routing``, into
``table-7.2[TAGS].md``). The questions: does DCRL still converge in no more episodes than CCRL
(10 [10, 20] and 10 [10, 10] in the matching settings), and how do its policies route against
MFRL's and against CCRL's of the same setting (12.8 s and 16.4 collisions, 9.0 s and 12.3, both
trained the whole budget)?
Then, written before it ran (the same session): CCRL with the better coach on the direction labels
stopped at convergence, as the protocol stops every run (``--coach-settings defaults`` with the
direction labels and the aggregate, without ``--keep-going``), 10 seeds, routed beside MFRL's runs
of the protocol; the question is whether its policies, trained some 30 episodes, route as its
whole-budget ones do (98 %, 9.0 s, 12.3 collisions).
After the DCRL runs (MuJoCo 4.2.0; ``coach-rl-convergence-links-imitation1-dagger-aggregate64-direction0.0025[-coachdefaults].md``,
``table-7.2-imitation1-dagger-aggregate64-direction0.0025[-coachdefaults].md``): with either coach
DCRL converged in 10 of 10 runs, median 10 [10, 10], 0.6 min per run; MFRL, trained again (its
runs were lost with session 20's), 10 of 10, median 45 [22, 105], as before. On peg-array DCRL on
the plain coaches 82 %, 7.9 s, 10.6 collisions per run; on the better coaches 88 %, 7.2 s, 8.7;
MFRL's policies 98 %, 14.5 s, 5.1 (5.3 when first routed, in an earlier session). Against CCRL
of the same settings trained the whole budget (12.8 s and 16.4; 9.0 s and 12.3) DCRL routes
faster and collides less, and against MFRL in half the time with 1.7-2.1 times the collisions.
MFRL's policies stopped at convergence command 0.32 rad (the quartiles at the 0.2 floor), its
whole-budget ones 0.76: its collisions are about the same either way.
After the CCRL run (``coach-rl-convergence-imitation1-dagger-aggregate64-direction0.0025-coachdefaults.md``,
``table-6.2-imitation1-dagger-aggregate64-direction0.0025-coachdefaults.md``): 10 of 10 converged,
median 10 [10, 10] (one at 20), 0.4 min per run; on peg-array 100 % success, 8.3 s [7.7, 8.9],
7.4 collisions per run, against MFRL's 98 %, 14.5 s and 5.1 in the same run: 0.57 times MFRL's
routing time, which meets Table 6.2's 0.6, and 1.45 times its collisions (the goal: 0.5). Stopped
at convergence these policies do better than those trained the whole budget (9.0 s, 12.3) and
come near their coach alone (7.3 s, 5.8 collisions, ``coach-alone.md``). They command 0.48 rad and
answer the obstacle's side in 6 % of the probe's states (MFRL's policies of the same run: 0.32
rad and 30 %).
Then, written before it ran (the same session): the same CCRL (the better coach, the direction
labels, the aggregate, stopped at convergence) at the thesis's 10 links (``--joints 9``), 10 seeds,
beside MFRL's 10-link runs read back, each final policy on peg-array at 9 joints for evaluation
seeds 0-3 (``--methods mfrl,ccrl --routing``, into ``table-6.2[TAGS].md``). The question is Table
7.2's at 10 links: does this CCRL route faster and collide less than the plain coach's (12.1 s,
21.8) and than DCRL's (7.6 s, 10.4), and against MFRL's (12.1 s, 6.2)?
After the run (``coach-rl-convergence-imitation1-dagger-aggregate64-direction0.0025-joints9-coachdefaults.md``,
``table-6.2-imitation1-dagger-aggregate64-direction0.0025-joints9-coachdefaults.md``): 10 of 10
converged, median 10 [10, 10], 0.4 min per run; MFRL (read back) 10/10, 30 [20, 88]. On peg-array
100 % success, 8.0 s [7.1, 9.3], 8.3 collisions per run; MFRL's policies 95 %, 12.1 s, 6.2: 0.66
times the routing time and 1.34 times the collisions. It routes faster and collides less than the
plain coach's CCRL (12.1 s, 21.8) and than DCRL on the plain coaches (7.6 s, 10.4).
Then, written before it ran (the same session): Fig. 7.7's sizes for the same CCRL (the better
coach, the direction labels, the aggregate, stopped at convergence), ``--methods ccrl --joints 5``
and ``--joints 11`` (6 and 12 links), 10 seeds each, Table 7.1's criterion and budget. The question
is Fig. 7.7's: does this CCRL converge at 6 links, where the plain coach's converged in 2 of 10, and
how does it compare with DCRL's 10 [10, 10] and 15 [10, 20] episodes at 6 and 12 links?
After the run (``coach-rl-convergence-imitation1-dagger-aggregate64-direction0.0025-joints5-coachdefaults.md``,
``...-joints11-coachdefaults.md``): at 6 links 10 of 10 converged, median 95 [45, 115] episodes,
2.6 min per run, the checks mostly at 7-9 of 10 before the streak; at 12 links 10 of 10, median
10 [10, 10], 0.4 min per run. Against DCRL's 10 and 15 this CCRL is slower at 6 links and no
slower at 12: the opposite of the thesis's Fig. 7.7, where CCRL falls behind beyond about 7 links.
Then, written before it ran (the same session): DCRL with the coaches at the interaction defaults
on the direction labels at 10 links (``--methods mfrl,dcrl --coach-settings defaults --joints 9
--routing``, MFRL's 10-link runs read back), 10 seeds, stopped at convergence, routed on peg-array
for evaluation seeds 0-3; beside this CCRL at 10 links (8.0 s, 8.3 collisions) and DCRL on the
plain coaches (7.6 s, 10.4).
After the run (``coach-rl-convergence-links-imitation1-dagger-aggregate64-direction0.0025-joints9-coachdefaults.md``,
``table-7.2-imitation1-dagger-aggregate64-direction0.0025-joints9-coachdefaults.md``): 10 of 10
converged, median 20 [10, 35], 0.7 min per run; on peg-array 82 % success, 6.6 s, 11.3 collisions
per run (5.8 in the successful runs), against MFRL's 95 %, 12.1 s and 6.2: no fewer collisions
than on the plain coaches (10.4); at 10 links CCRL with the better coach collides least of the
coached methods (8.3).

Fig. 7.7's episodes side (``--joints N``: the ACM-R5 with N joints, N + 1 links). Protocol,
fixed before it ran (2026-12-20, after DCRL with the DAgger labels had converged at 8 joints):
DCRL with ``imitation = 1``, ``imitate = "all"``, k = 1, 10 training seeds at 5 joints (6 links)
and at 11 joints (12 links), Table 7.1's criterion and budget on train-coach; the ratio of the
median episodes to convergence at 12 links to that at 6 (the issue's goal: at most 2.5). CCRL is
not run at these sizes: it does not converge reliably at 8 joints. After the run
(``fig-7.7-episodes-imitation1-dagger.md``): 10/10 at both sizes, median 100 [60, 138] episodes at
6 links and 40 [32, 65] at 12, a ratio of 0.40. The two sizes ran side by side, one core each.
CCRL at the same sizes (``--sizes 5,11 --methods dcrl,ccrl --imitation 1 --imitate all``, the
DCRL runs read back). Protocol, fixed before it ran (2026-12-21): CCRL with the DAgger labels,
k = 1, 10 training seeds at 5 joints (6 links) and 11 joints (12 links), the same criterion and
budget, one core; reported beside DCRL's rows: the converged fraction and median at each size,
and the minutes per run. The question is Fig. 7.7's: does CCRL fall behind DCRL as the links grow
(the thesis: beyond about 7 links)? At 10 links it converged in 0 of 10 seeds.
After the run (MuJoCo 4.2.0, one core; ``fig-7.7-episodes-imitation1-dagger.md``): CCRL 9/10
converged at 6 links, median 100 [30, 160], 2.3 min per run; 0/10 at 12 links, 6.3 min per run;
DCRL's rows (read back) 10/10 at both.

Table 7.2 at the thesis's 10 links (``--joints 9``, then
``routing_experiment(..., joints=9, name="table-7.2-10-links")``). Protocol, fixed before it
ran (2026-12-20): DCRL with the DAgger labels (``imitation = 1``, ``imitate = "all"``) and MFRL,
10 training seeds each on train-coach at 9 joints, Table 7.1's criterion and budget; each final
policy run uncoached on peg-array at 9 joints for evaluation seeds 0-3. CCRL and DLDC are left out
for the session's time (CCRL does not converge reliably; a DLDC run takes 6 min). After the run:
DCRL 10/10, median 35; MFRL 10/10, 30; on peg-array DCRL 98 %, 9.2 s, 11.3 collisions, MFRL 95 %,
12.1 s, 6.2 (``table-7.2-10-links.md``).

Table 7.2 at 10 links for CCRL (``--methods ccrl --imitation 1 --imitate all --joints 9``, then
``routing_experiment((("ccrl", 1.0),), joints=9, imitation=1, imitate="all",
name="table-7.2-10-links-ccrl")``). Protocol, fixed before it ran (2026-12-20, a later session):
CCRL with the DAgger labels, k = 1, 10 training seeds on train-coach at 9 joints, Table 7.1's
criterion and budget; each final policy run uncoached on peg-array at 9 joints for evaluation
seeds 0-3, beside DCRL's and MFRL's rows of ``table-7.2-10-links.md``. After the run: 0/10
converged; on peg-array 68 % success, 11.9 s, 21.2 collisions (``table-7.2-10-links-ccrl.md``).
Then, its protocol written
before it started, DLDC on its own reward (``--methods dldc --reward progress --joints 9``, 10
training seeds, the same criterion and budget, then ``routing_experiment((("dldc", 1.0),),
joints=9, reward="progress", name="table-7.2-10-links-dldc")``, evaluation seeds 0-3). It was
stopped after one finished seed for the session's time, beside CCRL's runs, and finished in the
next session (the same command; the finished runs are read back). After the run: 0/10 converged
(5.5 min per run); on peg-array 22 % success, 15.4 s, 18.8 collisions
(``coach-rl-convergence-links-progress-joints9.md``, ``table-7.2-10-links-dldc.md``).

``--reward progress`` trains the per-link methods (``--methods dldc``) on DLDC's own reward,
Sartoretti et al.'s forward progression (``robots.sim.links_env``), written to
``coach-rl-convergence-links-progress.md``. Protocol, fixed before it ran: DLDC, 10 training
seeds, Table 7.1's criterion and budget; the question is whether DLDC converges at all on its own
reward within 300 episodes (the thesis: 11k-19k episodes, and a local minimum where the snake
"crawls around without approaching further").

``--scene train-coach-hard`` trains and evaluates on the scene ``bench/coach_scene.py`` chose
(``docs/results/coach-scene.md``: ``train-coach`` with the start heading jittered by 1.6 rad, where
holding the start shape and random increments reach the target from 0 of the 10 evaluation
seeds and the coach alone from 10). Protocol, fixed before it ran (2026-12-21, before any training
on that scene): MFRL, CCRL as the thesis trains it (k = 1, the alternation, the agent's action
credited) and CCRL imitating its coach's realised actions at the coached steps (``--imitation
1``, the a-priori weight above), 10 training seeds each, Table 6.1's criterion, budget (300
episodes) and SB3's update; the two CCRL rows in that order of priority, then DCRL on its
coaches' DAgger labels (``--methods dcrl --imitation 1 --imitate all``) if the session's time
allows. The question is the thesis's mechanism: where exploring alone rarely finds the reward,
does the coach make CCRL converge in at most half MFRL's median episodes, with at least 9 of 10
seeds? A run that does not converge within the budget counts as later than every converged one,
so if 5 or more MFRL runs do not converge, MFRL's median is beyond 300 and a CCRL median of at
most 150 meets the ratio.
After the start (2026-12-21): 13 of the first 14 runs to finish failed at a reset whose start pose
lay over the obstacle (the heading jitter points some starts back; 4 of 200 seeds, and a run
resets 300 times). The run was stopped and the scene withdrawn (``bench/coach_scene.py`` now
checks that every seed starts clear; no candidate passes). The one run that finished, MFRL seed
2, converged at 20 episodes (checks 0, 9, 10, 9). ``--scene`` stays for any scene that passes.

``--coach-settings defaults`` gives the coach the controllers' interaction defaults (the
reflected walk, now with a form for the modulated dynamics, the centroid anchor, the near set from
the predicted links) instead of the plain settings every coach RL table above was measured with.
Alone on peg-array with its 100 particles that coach collides 5.8 times per run against the plain
coach's 8.6, with 100 % success against 82 % (``bench/coach_alone.py``, ``coach-alone.md``).
Protocol, fixed before it ran (2026-12-21): CCRL imitating its coach's realised actions at the
coached steps (``--imitation 1``, the setting whose policies routed fastest in Table 6.2), then
CCRL as the thesis trains it, each k = 1, the alternation, SB3's update, 10 training seeds on
train-coach under Table 6.1's criterion and budget, beside MFRL's 10 runs read back from
``runs/coach-rl-session12``; then each setting's final policies uncoached on peg-array for
evaluation seeds 0-3 beside MFRL's (``routing_experiment``). The questions: does CCRL converge in
at most half MFRL's median episodes with at least 9 of 10 seeds, and do its policies route in at
most 0.6x and collide at most 0.5x MFRL's? Reading, fixed first: the better coach alone still
collides 1.1x as often as MFRL's policies, so the collision goal is not expected; the measure is
whether CCRL's collisions follow its coach's down (8.5 per run with the plain coach and imitation).
After the start: the first two seeds ran with the agent's push reflected at the box like the
walk's noise, so that a push past the gait's cap turned into a push down. Stopped at 240-250
episodes: their coached episodes reached the target in 98-99 % of cases, their uncoached ones in
3-4 %, and no check reached more than 1 of 10. The push now saturates at the box (the noise is
still reflected), and the protocol was started again from seed 0 with nothing else changed. The
labels hardly differ (random agents, 6 coached episodes: the coach's realised amplitude
increments are 34 % down, 43 % keep, 23 % up at the defaults, against 5 / 92 / 3 % with the plain
coach, whose particles drift past the cap that the executed shape is clamped to).
After the run (MuJoCo 4.2.0; ``coach-rl-convergence-imitation1-coachdefaults.md``,
``coach-rl-convergence-coachdefaults.md``, ``table-6.2-coachdefaults-imitation.md``,
``table-6.2-coachdefaults.md``): imitating the better coach, CCRL converged in 1 of 10 runs (at
270); as the thesis trains it, in 4 of 10 (median 205 [170, 222]); MFRL, read back, 10 of 10
(median 45). On peg-array 15 % success and 11.9 collisions, and 88 % and 8.5; MFRL 98 % and 5.3.
Neither question is answered yes: the better coach makes CCRL learn less.
These runs pushed the particles to ``clip(x + k a)``; the committed walk moves them by
``clip(x + k a) - clip(x)``, so that k = 0 leaves a particle outside the box where it is (as the
reflected walk does). The two differ only for particles outside the box, i.e. at the first update
from the prior's draws: afterwards every particle is inside.

``--coach-settings controller`` gives CCRL's coach CenBC's own defaults: the interaction defaults
with its obstacle factors scored at four instants over the horizon (``sweep = 4``,
``CONTROLLER_DEFAULTS``), which brought CenBC's ratio on peg-array to 0.48. Protocol, written
before it ran (2026-12-21, session 24): first ``bench/coach_alone.py`` again at today's defaults,
whose row "CenBC, the toolkit's defaults, 100 particles" is now this coach alone. Then CCRL on the
direction labels with the aggregate, stopped at convergence (``--methods mfrl,ccrl --imitation 1
--imitate all --imitation-batch 64 --label-deadband 0.0025 --coach-settings controller --routing
--runs runs/coach-rl-session12``), 10 training seeds, k = 1, beside MFRL's 10 runs read back,
routed on peg-array for evaluation seeds 0-3. The question: do its policies' collisions follow
their coach's down from the ``defaults`` coach's (7.4 per run, 1.45x MFRL's; that coach alone
5.8), and do they reach 0.5x MFRL's? Reading, fixed first: if the coach alone collides more than
half as often as MFRL's policies, the goal is not expected, as before.

``--state-frame body`` measures the whole-body agents' state (6.1) and its obstacle reward from the
whole body (``TrainConfig.state_frame``; ``robots.sim.env.agent_state``: the obstacle nearest any
link centre, bearings from the body's centroid and mean heading), written to ``...-bodyframe.md``.
Protocol, written before it ran (2026-12-22, session 28). The reason: the thesis's Section 7.1.2
says CCRL's state measures the relative pose to the objects from the whole body (Fig. 7.5's dashed
rectangle), where ours measured it from the head; CCRL's policies made 1.2 head and 3.9 body
collisions per run (``head-collisions-policies.md``), and a state seen from the head cannot see a
body collision coming. The run: CCRL in the best setting so far (the direction labels with the
aggregate and the coach at its controller's defaults, stopped at convergence: ``--methods mfrl,ccrl
--imitation 1 --imitate all --imitation-batch 64 --label-deadband 0.0025 --coach-settings controller
--state-frame body --routing --runs runs/coach-rl-bodyframe``) and MFRL, both in the body frame, 10
training seeds each, k = 1, Table 6.1's criterion and budget, routed on peg-array for evaluation
seeds 0-3 (40 runs per method). In the same session the head-frame policies of that setting
(``table-6.2-imitation1-dagger-aggregate64-direction0.0025-coachcontroller.md``: CCRL 5.1 collisions,
MFRL 5.1) are routed again beside them, read back from their run folders. The questions: (1) is the
convergence goal still met (CCRL at most half MFRL's median episodes, at least 9 of 10 converged)?
(2) Table 6.2's goals within the body frame: CCRL's routing time at most 0.6x and its collisions at
most 0.5x MFRL's? (3) do CCRL's collisions fall below the head frame's, toward its coach alone's
3.4? Reading, fixed first: the coach alone collides 0.66 times as often as the head-frame MFRL; if
the body-frame MFRL collides about as often as the head-frame one, the goal asks CCRL's policies to
collide less than their coach, which is not expected. The defaults stay the head frame this session
whatever the result (every table of docs/results was measured in it); the result is reported.
After the run (2026-12-22, MuJoCo 4.2.0; ``coach-rl-convergence-...-coachcontroller-bodyframe.md``,
``table-6.2-...-coachcontroller-bodyframe.md``): the body frame makes both methods worse. CCRL
converged in 10 of 10 runs, median 30 [20, 30] episodes (head frame: 10 [10, 10]); MFRL in 7 of 10,
median 110 [80, 115] (head frame: 10 of 10, 45). On peg-array CCRL succeeds in 88 % of the runs, in
7.8 s, with 9.7 collisions per run (5.4 in its successful runs); MFRL in 50 %, 18.5 s, 13.0 (7.9).
(1) yes (30 against 110); (2) within the frame, routing 0.42x and collisions 0.75x: the time goal
met, the collision goal not; (3) no: CCRL collides more than in the head frame (5.1).

Follow-up, written after that result was seen and before it ran (2026-12-22, session 28): the body
frame changed two things at once, the obstacle (nearest any link, not the head) and the frame the
target's bearing is measured in (the body's centroid and mean heading, not the head). The second is
what steers to the target; the first is what the diagnosis is about. ``--state-frame
body-obstacle`` changes only the first: the head's pose, the obstacle nearest any link (its gap to
that link, its bearing from the head), the obstacle reward on that gap. The same run otherwise
(``--state-frame body-obstacle --runs runs/coach-rl-bodyframe``, 10 seeds per method, routed on
peg-array seeds 0-3), with the same questions and reading; not made a default this session.
After the run (``...-coachcontroller-body-obstacleframe.md``): CCRL 10/10, median 10 [10, 10]; MFRL
10/10, 45 [30, 68]. On peg-array CCRL 100 %, 8.6 s, 6.7 collisions; MFRL 50 %, 13.7 s, 19.0. (1) yes;
(2) routing 0.63x, collisions 0.35x: the collision ratio is below 0.5 only because MFRL collides
almost four times as often as in the head frame, and the time misses 0.6; (3) no, 6.7 against 5.1:
``bench/head_collisions.py --policies --frame body-obstacle`` counts 1.3 head and 5.4 body collisions
per run (head frame: 1.2 and 3.9), so the body's obstacle in view does not lower the body's collisions.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pgm_snake.rl.experiment import UPDATES, _tags, convergence_experiment, link_episodes_experiment, routing_experiment  # noqa: E402
from pgm_snake.rl.training import COACH_SETTINGS, IMITATE, IMITATION_UNTIL, PER_LINK  # noqa: E402
from robots.sim.env import STATE_FRAMES  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--modulation", type=float, default=1.0)
    ap.add_argument("--out", default="docs/results")
    ap.add_argument("--runs", default="runs/coach-rl")
    ap.add_argument("--methods", default="mfrl,ccrl", help="comma-separated (MFRL and DLDC do not depend on k)")
    ap.add_argument("--observe-coach", action="store_true", help="CCRL's agent state says whether the episode is coached")
    ap.add_argument("--update", choices=sorted(UPDATES), default="sb3",
                    help="the agent's update: SB3's A2C defaults (the protocol's) or the lower-variance 'stable' one")
    ap.add_argument("--imitation", type=float, default=0.0, help="CCRL's imitation weight on the coach's realised actions")
    ap.add_argument("--imitate", choices=IMITATE, default="coached",
                    help="with --imitation: the coached steps only, or all (the coach labels the uncoached ones: DAgger)")
    ap.add_argument("--imitation-batch", type=int, default=None,
                    help="with --imitation: each imitation step on N steps drawn from every label so far (DAgger's aggregate)")
    ap.add_argument("--label-deadband", type=float, default=None,
                    help="the coach's labels: the direction of its change, keep within this many radians")
    ap.add_argument("--reward", choices=["route", "progress"], default="route", help="the per-link methods' reward")
    ap.add_argument("--joints", type=int, default=None, help="the ACM-R5's joints (default: the preset's 8; Fig. 7.7: 5-12)")
    ap.add_argument("--scene", default="train-coach", help="the training scene, shipped or a JSON file (default: the protocol's train-coach)")
    ap.add_argument("--coach-settings", choices=COACH_SETTINGS, default="plain",
                    help="the coach's interaction settings: the protocol's plain ones, the toolkit's defaults, or those of "
                         "the controller the coach is (CenBC's own)")
    ap.add_argument("--sizes", default=None, help="Fig. 7.7's episodes side: two joint counts, e.g. 5,11 (6 and 12 links)")
    ap.add_argument("--keep-going", action="store_true", help="every run trains the whole budget, not only until convergence")
    ap.add_argument("--imitation-until", choices=IMITATION_UNTIL, default="end",
                    help="with --imitation and --keep-going: the imitation term stops at convergence")
    ap.add_argument("--state-frame", choices=STATE_FRAMES, default="head",
                    help="CCRL, MFRL: the agent's state (6.1) and obstacle reward measured from the head (the protocol's) or the whole body")
    ap.add_argument("--routing", action="store_true",
                    help="then each method's final policies uncoached on peg-array, evaluation seeds 0-3 (Table 6.2; Table 7.2 with dcrl or dldc)")
    a = ap.parse_args()
    if a.sizes:
        sizes = tuple(int(n) for n in a.sizes.split(","))
        paths = link_episodes_experiment(sizes, tuple(m for m in a.methods.split(",") if m), a.seeds, a.jobs, a.runs, a.out,
                                         observe_coach=a.observe_coach, update=a.update, imitation=a.imitation,
                                         imitate=a.imitate, imitation_batch=a.imitation_batch, label_deadband=a.label_deadband, reward=a.reward)
        print(paths[0].read_text())
        return 0
    settings = dict(observe_coach=a.observe_coach, update=a.update, imitation=a.imitation, imitate=a.imitate,
                    imitation_batch=a.imitation_batch, label_deadband=a.label_deadband, reward=a.reward, joints=a.joints,
                    training_scene=a.scene, coach_settings=a.coach_settings, keep_going=a.keep_going,
                    imitation_until=a.imitation_until, state_frame=a.state_frame)
    methods = tuple(m for m in a.methods.split(",") if m)
    paths = convergence_experiment(methods, a.seeds, a.modulation, a.jobs, a.runs, a.out, **settings)
    print(paths[0].read_text())
    if a.routing:  # the same runs (every method at the same k, as convergence_experiment trains them)
        table = "table-7.2" if set(methods) & set(PER_LINK) else "table-6.2"  # per-link methods: Table 7.2
        paths = routing_experiment(tuple((m, a.modulation) for m in methods), a.seeds, jobs=a.jobs, runs=a.runs, out=a.out,
                                   echo=False, name=table + _tags(settings), **settings)
        print(paths[0].read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
