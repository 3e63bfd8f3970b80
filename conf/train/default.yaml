# Run length, replicas and bookkeeping.
n_seeds: 1                   # S independent replicas trained side by side in one process (own worlds, networks, memories)
episodes: 16000              # [paper] training episodes per replica; a replica that finishes first is frozen
env_steps: 0                 # a budget in env steps instead (0: none): at this step every replica still training is
                             # frozen and the run ends, whatever episode it is in; with both, the first reached ends it
eval_every_steps: 10000      # greedy evaluation every this many env steps (0: never)
eval_episodes: 10            # greedy test episodes per replica in each periodic evaluation
final_eval_episodes: 20      # greedy test episodes per replica for the final score
log_every_steps: 1000        # scalars (the logger of conf/logger/) and progress-bar statistics every this many env steps
checkpoint_every_steps: 10000  # atomic checkpoint every this many env steps (0: only at the end)
threads: 1                   # torch intra-op threads (0: torch's default); 1 is fastest for these small nets
flush_denormal: true         # flush subnormal floats (< 1.2e-38) to 0: decaying Adam moments become subnormal and
                             # make updates several times slower on CPU (docs/benchmarks.md); false: IEEE subnormals
progress: true               # tqdm progress bar (silent anyway when stderr is not a terminal)
retire_finished: true        # a finished replica leaves the batch, so the run's tail costs only the live replicas;
                             # false: it keeps stepping in lockstep (how the runs in docs/reproduction.md were made)
device: cpu                  # where the learners' networks, replay memories and updates live: cpu, or cuda / cuda:<index>
                             # (a GPU: the fused update; the worlds stay on the CPU, and a seed's numbers differ from
                             # the CPU's in float rounding). A run may resume on another device
