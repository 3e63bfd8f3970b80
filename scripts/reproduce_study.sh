#!/usr/bin/env bash
# The reproduction studies of docs/reproduction.md, in parts that each finish in under two hours on this
# 2-core machine (planned from rates measured 2026-12-14; the plan and the real wall times are in
# docs/reproduction.md). A part cut off resumes from its checkpoints when run again.
#
# Usage: bash scripts/reproduce_study.sh PART [PART ...]     (from the repository root, with the virtualenv's
#        python first on PATH, e.g. after `source .venv/bin/activate`)
#
# Paper-length parts (Table 2 as written: ε annealed over 250,000 steps):
#   fig4        n = 8, 8 replicas x 16,000 episodes, with and without R_rot (2 jobs side by side; ran in 84 min)
#   fig4-report the ablation's numbers and figure into docs/reproduction/paper_length/
#   fig4b       the same with seed 1: 8 more replicas per arm, independent of fig4's (Fig. 4 with 16 per arm);
#               fig4 and fig4b each archive their runs into docs/reproduction/paper_length_16/runs/ (commit it:
#               the two parts may run on two machines)
#   fig4-16-report  the 16-replica ablation (the archived fig4 and fig4b pooled) into docs/reproduction/paper_length_16/
#   fig5a       team sizes 10, 9; 10 replicas x 8,000 episodes each    (ran in 92 min, beside a third run)
#   fig5b       team sizes 8, 7                                        (ran in 64 min)
#   fig5c       team sizes 6, 5                                        (ran in 58 min)
#   fig5d       team sizes 4, 3                                        (ran in 55 min)
#   fig5e       team sizes 2, 1                                        (ran in 54 min; times of 2026-12-21, Zen 3)
#   fig5-report the kept networks of the sizes trained here (top 5 of 10 replicas, float16) published into
#               networks/kept_networks_n<i>.pt; the transfer matrix of every published size, evaluated from
#               those files (noise 0 and 0.1; rows of sizes with no published file are kept from the committed
#               transfer.json), the diagonal's noise curve (0, 0.05, 0.1, 0.2, 0.3), the learning curves
#               (curves_n<sizes>.png), the training table (training.csv: every replica's final score; rows of
#               other sizes kept) and the claims' verdicts (claims.json, claims.md), into
#               docs/reproduction/paper_fig5/ (a few minutes)
#   sensitivity n = 8 with env.on_wall=continue and with env.obs_scalars=[alpha,omega,v] (no β), side by side (ran in 79 / 72 min)
#   sensitivity-report  each variant's row i = 8 of the matrix and its training table, and how far each moves
#               the headline numbers from the Fig. 5 study's n = 8, into docs/reproduction/paper_sensitivity/
#   inputs75a   the 75-input question at n = 8 (docs/reproduction.md): no α and no ω, side by side
#   inputs75b   no v (the no-β run is the sensitivity part's)
#   inputs75-report  each 75-input variant's row i = 8 and training table against the Fig. 5 study's n = 8,
#               into docs/reproduction/paper_inputs75/ (needs fig5b's retrained n = 8 in fig5-report)
#   fig5v-a ... fig5v-e  the 75-input variant the 75-input question chose (no v: env.obs_scalars=[alpha,beta,omega])
#               at the Fig. 5 protocol, sizes 10 and 9, 7 and 6, 5 and 4, 3 and 2, then 1 (n = 8 is inputs75b's
#               run), into outputs/sweeps/paper_fig5_no_v/ (about 4 h of both cores in all)
#   fig5v-report  the no-v diagonal (kept networks of the sizes trained, N_i^i at noise 0), Fig. 5's claim 1 on it
#               and its difference to the Fig. 5 study's diagonal, into docs/reproduction/paper_fig5_no_v/
# The earlier, shorter study (1,500 / 500 episodes, ε over 15,000 / 5,000 steps), as it was run in 2 h:
#   short       its Fig. 4 and Fig. 5 sweeps, the transfer matrix, figures and report into docs/reproduction/
set -euo pipefail
SWEEPS=outputs/sweeps
t0=$(date +%s)
stamp() { echo "[$(( $(date +%s) - t0 )) s] $*"; }
PAPER_SIZES="experiment=paper train.episodes=8000 train.n_seeds=10 reward=full hydra/launcher=local"

NO_V=(no_v "env.obs_scalars=[alpha,beta,omega]")  # the 75-input variant at every size (parts fig5v-*)
INPUTS75=(no_alpha "[beta,omega,v]" no_omega "[alpha,beta,v]" no_v "[alpha,beta,omega]")
inputs75_run() {  # one 75-input variant of n = 8 in the background: NAME SCALARS
    mkdir -p $SWEEPS/paper_inputs75
    python train.py $PAPER_SIZES env.n_agents=8 "env.obs_scalars=$2" hydra.run.dir=$SWEEPS/paper_inputs75/n8_$1 \
        > $SWEEPS/paper_inputs75/$1.log 2>&1 &
}

# Fig. 4 with 16 replicas per arm is trained in two parts of 67–96 min of both cores (AMD EPYC Zen 4, 2026-12-21), which need not run on
# one machine (outputs/ lives on one): each part archives its runs (run.json, result.json, the reports' columns of
# episodes.csv, compressed: boxpush.analysis.archive) into the committed folder the report reads
FIG4_ARCHIVE=docs/reproduction/paper_length_16/runs
fig4_part() {  # SEED: 8 replicas per arm, with and without R_rot, then their archive
    stamp "Fig. 4 at the paper's length, seed $1: 8 agents x 8 replicas x 16,000 episodes, with and without R_rot"
    python train.py -m experiment=paper env.n_agents=8 train.n_seeds=8 seed=$1 reward=full,no_rotation \
        hydra/launcher=local hydra.sweep.dir=$SWEEPS/paper_fig4
    python -m boxpush.analysis.archive $SWEEPS/paper_fig4/n8_s$1_* --out $FIG4_ARCHIVE
}

fig5_sizes() {  # one Fig. 5 part: SIZES [NAME OVERRIDE]: the given team sizes, two jobs at a time, into the
    # Fig. 5 sweep folder (paper_fig5), or with NAME and a train.py OVERRIDE into paper_fig5_NAME
    local sweep=$SWEEPS/paper_fig5 subdir='n${env.n_agents}_s${seed}_full' extra=()
    [ -n "${2:-}" ] && { sweep=${sweep}_$2; subdir="n\${env.n_agents}_s\${seed}_$2"; extra=("$3"); }
    stamp "Fig. 5 at the paper's schedule${2:+ ($2)}: team sizes $1, 10 replicas x 8,000 episodes each"
    python train.py -m $PAPER_SIZES "env.n_agents=$1" "${extra[@]}" hydra.sweep.dir=$sweep "hydra.sweep.subdir=$subdir"
}

part() {
    case "$1" in
    fig4) fig4_part 0 ;;
    fig4b) fig4_part 1 ;;
    fig4-16-report)
        stamp "Fig. 4 with 16 replicas per arm (seeds 0 and 1 pooled): the stated tests' numbers and outcomes"
        python -m boxpush.studies.ablation $FIG4_ARCHIVE --then docs/reproduction/fig4_curves.csv \
            --out docs/reproduction/paper_length_16 ;;
    fig4-report)
        stamp "Fig. 4 numbers with intervals over replicas, the earlier study beside it"
        # seed 0's runs only (archived by part fig4): fig4b's seed-1 runs share the folder, and fig4-16-report pools both
        python -m boxpush.studies.ablation $FIG4_ARCHIVE/n8_s0_* --then docs/reproduction/fig4_curves.csv \
            --out docs/reproduction/paper_length ;;
    fig5v-a) fig5_sizes 10,9 "${NO_V[@]}" ;;
    fig5v-b) fig5_sizes 7,6 "${NO_V[@]}" ;;
    fig5v-c) fig5_sizes 5,4 "${NO_V[@]}" ;;
    fig5v-d) fig5_sizes 3,2 "${NO_V[@]}" ;;
    fig5v-e) fig5_sizes 1 "${NO_V[@]}" ;;
    fig5v-report)
        OUT=docs/reproduction/paper_fig5_no_v
        RUNS=()  # the sizes trained so far (n = 8 is the 75-input question's run); claim 1 says "incomplete" until all are
        for run in $SWEEPS/paper_fig5_no_v $SWEEPS/paper_inputs75/n8_no_v; do [ -e "$run" ] && RUNS+=("$run"); done
        # the kept networks are written outside docs/ (the Fig. 5 study's 7.8 MB are the published ones), in
        # float16 as those are, so that both diagonals are evaluated from networks rounded alike
        KEPT=$SWEEPS/paper_fig5_no_v_kept
        stamp "no v: training table, kept networks (best 5 of 10, float16), the diagonal N_i^i at noise 0"
        python -m boxpush.analysis.training_table "${RUNS[@]}" --out "$OUT/training.csv"
        python -m boxpush.evaluation.kept "${RUNS[@]}" --out "$KEPT"
        for kept in "$KEPT"/kept_networks_n*.pt; do
            i=${kept##*_n}; i=${i%.pt}
            python evaluate.py "sources=[$kept]" "train_sizes=[$i]" "test_sizes=[$i]" "noise=[0.0]" \
                output_dir="$OUT/diagonal/n$i"
            rm -f "$OUT/diagonal/n$i"/*.png  # a 1 x 1 matrix's figures show one number each
        done
        stamp "no v: claim 1 on its diagonal, and its diagonal minus the Fig. 5 study's"
        python -m boxpush.studies.variant_diagonal docs/reproduction/paper_fig5 "$OUT" | tee "$OUT/diagonal.md" ;;
    fig5a) fig5_sizes 10,9 ;;
    fig5b) fig5_sizes 8,7 ;;
    fig5c) fig5_sizes 6,5 ;;
    fig5d) fig5_sizes 4,3 ;;
    fig5e) fig5_sizes 2,1 ;;
    fig5-report)
        OUT=docs/reproduction/paper_fig5
        # outputs/ lives on one machine only: rows of sizes trained elsewhere (or before outputs/ was lost)
        # are kept from the committed matrix, which records in protocol.rows_from where each row came from
        EARLIER=()
        [ -f "$OUT/transfer/transfer.json" ] && EARLIER=("add_rows_from=[$OUT/transfer/transfer.json]")
        stamp "training table: every finished size's replicas and their final greedy scores"
        python -m boxpush.analysis.training_table $SWEEPS/paper_fig5 --out "$OUT/training.csv"
        stamp "the kept networks (best 5 of 10) of every size trained here, published in float16"
        python -m boxpush.evaluation.kept $SWEEPS/paper_fig5 --out "$OUT/networks"
        # every row is evaluated from the published networks (so it recomputes from committed files); rows of
        # sizes with no published file yet come from the committed matrix
        stamp "transfer matrix: every published size on teams of 1-10, 100 episodes per cell, noise 0 and 0.1"
        python evaluate.py "sources=[$OUT/networks]" "noise=[0.0,0.1]" "${EARLIER[@]}" output_dir="$OUT/transfer"
        stamp "the diagonal N_i^i under 0-30 % random actions"
        for kept in "$OUT"/networks/kept_networks_n*.pt; do
            i=${kept##*_n}; i=${i%.pt}
            python evaluate.py "sources=[$kept]" "train_sizes=[$i]" "test_sizes=[$i]" "noise=[0.0,0.05,0.1,0.2,0.3]" \
                output_dir="$OUT/noise_diagonal/n$i"
            rm -f "$OUT/noise_diagonal/n$i"/*.png  # a 1 x 1 matrix's figures show one number each: the claims table has them
        done
        # the curves need each run's episodes.csv: the finished runs on this machine (a part still training
        # is left out), named by their sizes
        finished=$(for run in $SWEEPS/paper_fig5/n*_s0_full; do if [ -f "$run/result.json" ]; then echo "$run"; fi; done | sort -V)
        if [ -n "$finished" ]; then
            sizes=$(for run in $finished; do i=${run##*/n}; echo "${i%%_*}"; done | paste -sd_)
            stamp "learning curves of sizes ${sizes//_/, }"
            python plot.py curves $finished --out "$OUT/curves_n$sizes.png"
        fi
        stamp "the seven claims by their tests stated in docs/reproduction.md"
        python -m boxpush.studies.fig5_claims "$OUT" | tee "$OUT/claims.md" ;;
    sensitivity)  # two single runs, one per core (a multirun over both keys would train their product)
        mkdir -p $SWEEPS/paper_sensitivity
        python train.py $PAPER_SIZES env.n_agents=8 env.on_wall=continue \
            hydra.run.dir=$SWEEPS/paper_sensitivity/n8_on_wall_continue > $SWEEPS/paper_sensitivity/on_wall.log 2>&1 &
        on_wall=$!
        python train.py $PAPER_SIZES env.n_agents=8 'env.obs_scalars=[alpha,omega,v]' \
            hydra.run.dir=$SWEEPS/paper_sensitivity/n8_no_beta > $SWEEPS/paper_sensitivity/no_beta.log 2>&1 &
        no_beta=$!
        wait $on_wall; wait $no_beta ;;
    sensitivity-report)
        OUT=docs/reproduction/paper_sensitivity
        for name in on_wall_continue no_beta; do
            run=$SWEEPS/paper_sensitivity/n8_$name
            stamp "$name: row i = 8 of the transfer matrix in its own world (noise 0 and 0.1), its training table"
            python evaluate.py "sources=[$run]" "noise=[0.0,0.1]" output_dir="$OUT/$name/transfer"
            python -m boxpush.analysis.training_table "$run" --out "$OUT/$name/training.csv"
        done
        stamp "each variant's headline numbers against the Fig. 5 study's n = 8"
        python -m boxpush.studies.sensitivity docs/reproduction/paper_fig5 on_wall_continue=$OUT/on_wall_continue \
            no_beta=$OUT/no_beta --size 8 --out $OUT/sensitivity.json | tee $OUT/sensitivity.md ;;
    inputs75a)
        stamp "75 inputs at n = 8: no alpha and no omega, 10 replicas x 8,000 episodes each, side by side"
        inputs75_run "${INPUTS75[0]}" "${INPUTS75[1]}"; a=$!
        inputs75_run "${INPUTS75[2]}" "${INPUTS75[3]}"; b=$!
        wait $a; wait $b ;;
    inputs75b)
        stamp "75 inputs at n = 8: no v, 10 replicas x 8,000 episodes"
        inputs75_run "${INPUTS75[4]}" "${INPUTS75[5]}"; wait $! ;;
    inputs75-report)
        OUT=docs/reproduction/paper_inputs75
        VARIANTS=(no_beta=docs/reproduction/paper_sensitivity/no_beta)
        for name in no_alpha no_omega no_v; do
            run=$SWEEPS/paper_inputs75/n8_$name
            [ -f "$run/final_networks.pt" ] || { stamp "$name: not trained yet ($run), left out"; continue; }
            stamp "$name: row i = 8 of the transfer matrix in its own world (noise 0 and 0.1), its training table"
            python evaluate.py "sources=[$run]" "noise=[0.0,0.1]" output_dir="$OUT/$name/transfer"
            python -m boxpush.analysis.training_table "$run" --out "$OUT/$name/training.csv"
            VARIANTS+=("$name=$OUT/$name")
        done
        stamp "each 75-input variant against the Fig. 5 study's n = 8 (76 inputs)"
        python -m boxpush.studies.sensitivity docs/reproduction/paper_fig5 "${VARIANTS[@]}" --size 8 \
            --out $OUT/inputs75.json | tee $OUT/inputs75.md ;;
    short)
        OUT=docs/reproduction
        # train.retire_finished=false: the replicas step in lockstep to the end, as they did when this study was
        # run (before finished replicas could retire); train.flush_denormal=false: before subnormals were flushed
        OLD="train.retire_finished=false train.flush_denormal=false hydra/launcher=local"
        stamp "Fig. 4: 8 agents x 10 replicas x 1,500 episodes, with and without R_rot (experiment=study)"
        python train.py -m experiment=study env.n_agents=8 train.n_seeds=10 reward=full,no_rotation $OLD \
            hydra.sweep.dir=$SWEEPS/fig4
        stamp "Fig. 5: team sizes 1-10 with R_rot, 5 replicas x 500 episodes each (experiment=study_sizes)"
        python train.py -m experiment=study_sizes 'env.n_agents=range(1,11)' reward=full $OLD hydra.sweep.dir=$SWEEPS/fig5
        stamp "transfer matrix 10 x 10, 100 episodes per cell, noise 0 and 0.1"
        python evaluate.py "sources=[$SWEEPS/fig5]" output_dir="$OUT"
        stamp "figures and the report's numbers"
        python plot.py curves $SWEEPS/fig4/n8_s0_full_j0 $SWEEPS/fig4/n8_s0_no_rotation_j1 --out "$OUT/fig4.png"
        python plot.py curves $SWEEPS/fig5 --out "$OUT/curves_all_sizes.png"
        python plot.py trajectory $SWEEPS/fig4/n8_s0_full_j0 --out "$OUT/fig3.png"
        python -m boxpush.studies.report --runs $SWEEPS/fig4 $SWEEPS/fig5 --ablation $SWEEPS/fig4 --transfer "$OUT" \
            --out "$OUT" | tee "$OUT/report.txt" ;;
    *)
        echo "reproduce_study.sh: unknown part '$1' (fig4, fig4-report, fig4b, fig4-16-report, fig5a, fig5b, fig5c, fig5d, fig5e, fig5-report, sensitivity, sensitivity-report, inputs75a, inputs75b, inputs75-report, fig5v-a ... fig5v-e, fig5v-report, short)" >&2
        exit 2 ;;
    esac
}

[ $# -ge 1 ] || { sed -n '2,/^set -euo/p' "$0" | sed '$d'; exit 2; }
for p in "$@"; do part "$p"; done
stamp "done"
