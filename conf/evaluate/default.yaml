# @package _global_
# The transfer protocol (paper "Issues and Experiment Setup", Fig. 5). See boxpush/evaluation/transfer.py.
sources: []              # run folders, sweep folders or sweep summary.json files holding final_networks.pt
train_sizes: null        # training team sizes i to evaluate (null: every size found in the sources)
test_sizes: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]  # test team sizes j
rotation_weight: null    # evaluate only runs trained with this C_r (null: the sources must all share one)
top_k: null              # keep the K best replicas per i by final greedy score (null: half of those present; the paper: 50 of 100)
episodes: 100            # test episodes M per cell (i, j) and noise level (the paper: 100)
noise: [0.0, 0.1]        # probabilities of replacing each agent's action by a random one, per step (the paper: 0 and 0.1)
seed: 0                  # seeds every random choice (replicas, networks, noise, start jitter); a cell's draws depend on it and the cell's own i, j and noise alone
test_task: null          # the task the teams are tested on (null: the one they were trained on; a name from conf/task/: task transfer)
add_rows_from: []        # transfer.json files of earlier evaluations under the same protocol (test_sizes, noise, episodes, seed, top_k rule, C_r, world, observation layout): their rows of training sizes not evaluated here join the matrix (a row depends only on its own size's runs and the seed); protocol.rows_from says where each row came from
output_dir: null         # where the matrix and figures go (null: the Hydra run folder outputs/transfer/<date>/<time>_<token>)
