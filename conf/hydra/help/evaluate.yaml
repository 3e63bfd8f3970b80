# `python evaluate.py --help`: what evaluate.py does and its keys. Hydra's own options: --hydra-help.
app_name: evaluate.py
template: |
  evaluate.py: the transfer matrix N_i^j (the paper's Fig. 5): networks trained with i agents, deployed
  on teams of j agents, with and without random actions.

  Reads the final_networks.pt of finished runs; the cell (i, j, noise) scores `episodes` test episodes of
  teams drawn from the best top_k replicas of size i. A cell's numbers depend only on the runs of size i
  and the seed. Writes transfer.csv, transfer.json, heatmap_noise<p>.png per noise level and fig5.png
  into output_dir (default: outputs/transfer/<date>/<time>_<token>/).

  == Keys (key=value) ==
    sources=[A,B]           run folders, sweep folders or sweep summary.json files (required)
    test_sizes=[1,2,3]      test team sizes j (default: 1 to 10)
    train_sizes=[2,4]       training team sizes i (default: every size in the sources)
    noise=[0,0.1]           probability of replacing each agent's action by a random one, per step
    episodes=100            test episodes per cell and noise level
    top_k=50                replicas kept per i, by final greedy score (default: half of them)
    rotation_weight=0.1     use only runs trained with this C_r (needed when the sources mix several)
    seed=0                  seeds every draw: replicas, networks, noise, start jitter
    test_task=l             test on another task than the teams trained on (task transfer; conf/task/)
    add_rows_from=[F.json]  rows of sizes not evaluated here, from earlier transfer.json files (same protocol and world)
    output_dir=PATH         where the matrix and figures go

  == Examples ==
    python evaluate.py sources=[outputs/sweeps/<date>/<sweep>]
    python evaluate.py sources=[runA,runB] test_sizes=[1,2,3] noise=[0,0.1,0.3] episodes=100
    python evaluate.py --cfg job     # print the composed configuration and exit

  Every key is documented in conf/evaluate/default.yaml; README.md, "Transfer matrix", describes the
  protocol and outputs. Hydra's own options: --hydra-help.
