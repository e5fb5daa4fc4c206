# The whole study: data → Table 2 → Table 3 → reward grid → goal width → Table 1 → Table 1 on the dense preset →
# the hybrid at σ = 0.5 m → the DL stage at four epochs → Table 2 at three epochs →
# the residual hybrid at four DL epochs → reports/.
# DVC does not compose Hydra configs, so each stage calls the CLI with explicit overrides and depends on
# the conf/ groups every job composes (a profile or a default it composes changes what every stage computes), plus
# the row and ablation yamls of its own sweep: a new table's yamls leave the other tables' stages as they are
# (tests/test_pipeline.py checks that every yaml a stage's jobs compose is among its deps). A rerun
# stage is cheap where nothing it uses changed: each row is keyed by its config and the source of the modules
# it runs (hybrid/stages.py, register_row), and a row whose key matches a finished run in the store, or a committed
# run in results/ (hybrid/tracking/committed.py), is not computed again; stage outputs are cached the same way
# under .cache/stages. So each stage depends on the whole package here and the finer decision is the keys'.
stages:
  data:
    cmd: python -m hybrid.data.prepare profile=${profile}
    deps:
      - hybrid/core
      - hybrid/data
      - conf/config.yaml
      - conf/data
      - conf/profile
    params:
      - profile
    metrics:
      # the data's identity (its manifest hash) and its card's numbers; the table stages depend on this file, not on
      # the cache folder: .cache/data also holds the caches of other configs (the dense preset's stage writes its
      # own there), and a fresh machine rebuilds the same scenes under the same manifest hash
      - metrics/data.json:
          cache: false
  dl_table:
    cmd: >-
      python -m hybrid.train -m ablation=dl_table profile=${profile} seed=${seeds}
      hydra/launcher=joblib hydra.launcher.n_jobs=${jobs} num_threads=${threads}
      && python -m hybrid.report --metrics dl_table --metrics-out metrics/dl_table.json --profile ${profile}
    deps:
      - metrics/data.json
      - hybrid
      - conf/config.yaml
      - conf/data
      - conf/env
      - conf/eval
      - conf/hydra
      - conf/model
      - conf/policy
      - conf/predict
      - conf/profile
      - conf/reward
      - conf/rl
      - conf/stage
      - conf/tracker
      - conf/tracking
      - conf/trainer
      - conf/ablation/dl_table.yaml
      - conf/row/none.yaml
      - conf/row/type_attr.yaml
      - conf/row/dir_attr_type_stack.yaml
      - conf/row/type_attr_dir_stack.yaml
    params:
      - profile
      - seeds
      - jobs
      - threads
    metrics:
      - metrics/dl_table.json:
          cache: false
  rl_table:
    cmd: >-
      python -m hybrid.train -m ablation=rl_table profile=${profile} seed=${seeds}
      hydra/launcher=joblib hydra.launcher.n_jobs=${jobs} num_threads=${threads}
      && python -m hybrid.train -m ablation=rl_table_paper_rows profile=${profile} seed=${paper_rl_seeds}
      hydra/launcher=joblib hydra.launcher.n_jobs=${jobs} num_threads=${threads}
      && python -m hybrid.report --metrics rl_table --metrics-out metrics/rl_table.json --profile ${profile}
    deps:
      - metrics/data.json
      - hybrid
      - conf/config.yaml
      - conf/data
      - conf/env
      - conf/eval
      - conf/hydra
      - conf/model
      - conf/policy
      - conf/predict
      - conf/profile
      - conf/reward
      - conf/rl
      - conf/stage
      - conf/tracker
      - conf/tracking
      - conf/trainer
      - conf/ablation/rl_table.yaml
      - conf/ablation/rl_table_paper_rows.yaml
      - conf/row/vanilla.yaml
      - conf/row/vanilla_kin.yaml
      - conf/row/transformer.yaml
      - conf/row/transformer_kin.yaml
      - conf/row/transformer_kin_agents.yaml
      - conf/row/vanilla_kin_residual.yaml
      - conf/row/transformer_kin_residual.yaml
      - conf/row/vanilla_kin_dagger.yaml
      - conf/row/transformer_kin_dagger.yaml
    params:
      - profile
      - seeds
      - paper_rl_seeds
      - jobs
      - threads
    metrics:
      - metrics/rl_table.json:
          cache: false
  reward_weights:
    cmd: >-
      python -m hybrid.train -m ablation=reward_weights profile=${profile} reward.alpha=0.6
      hydra/launcher=joblib hydra.launcher.n_jobs=${jobs} num_threads=${threads}
      && python -m hybrid.report --metrics reward_weights --metrics-out metrics/reward_weights.json --profile ${profile}
    deps:
      - metrics/data.json
      - hybrid
      - conf/config.yaml
      - conf/data
      - conf/env
      - conf/eval
      - conf/hydra
      - conf/model
      - conf/policy
      - conf/predict
      - conf/profile
      - conf/reward
      - conf/rl
      - conf/stage
      - conf/tracker
      - conf/tracking
      - conf/trainer
      - conf/ablation/reward_weights.yaml
    params:
      - profile
      - jobs
      - threads
    metrics:
      - metrics/reward_weights.json:
          cache: false
  goal_width:
    # the goal heat map's width σ under Table 3's protocol (ablation=goal_width; not a table of the paper)
    cmd: >-
      python -m hybrid.train -m ablation=goal_width profile=${profile} seed=${seeds}
      hydra/launcher=joblib hydra.launcher.n_jobs=${jobs} num_threads=${threads}
      && python -m hybrid.report --metrics goal_width --metrics-out metrics/goal_width.json --profile ${profile}
    deps:
      - metrics/data.json
      - hybrid
      - conf/config.yaml
      - conf/data
      - conf/env
      - conf/eval
      - conf/hydra
      - conf/model
      - conf/policy
      - conf/predict
      - conf/profile
      - conf/reward
      - conf/rl
      - conf/stage
      - conf/tracker
      - conf/tracking
      - conf/trainer
      - conf/ablation/goal_width.yaml
      - conf/row/transformer_kin.yaml
      - conf/row/transformer_kin_sigma1.yaml
      - conf/row/transformer_kin_sigma05.yaml
      - conf/row/vanilla_kin.yaml
      - conf/row/vanilla_kin_sigma1.yaml
    params:
      - profile
      - seeds
      - jobs
      - threads
    metrics:
      - metrics/goal_width.json:
          cache: false
  main_table:
    cmd: >-
      python -m hybrid.train -m ablation=main_table profile=${profile} seed=${seeds}
      hydra/launcher=joblib hydra.launcher.n_jobs=${jobs} num_threads=${threads}
      && python -m hybrid.report --metrics main_table --metrics-out metrics/main_table.json --profile ${profile}
    deps:
      - metrics/data.json
      - hybrid
      - conf/config.yaml
      - conf/data
      - conf/env
      - conf/eval
      - conf/hydra
      - conf/model
      - conf/policy
      - conf/predict
      - conf/profile
      - conf/reward
      - conf/rl
      - conf/stage
      - conf/tracker
      - conf/tracking
      - conf/trainer
      - conf/ablation/main_table.yaml
      - conf/row/main.yaml
      - conf/row/hybrid_residual.yaml
    params:
      - profile
      - seeds
      - jobs
      - threads
    metrics:
      - metrics/main_table.json:
          cache: false
  main_table_dense:
    # Table 1 on the dense-interaction preset (data=synthetic_dense), where scene compatibility is measurable: its
    # own DL stage and policies, trained on that preset's train split. It prepares its data itself (in .cache/data)
    cmd: >-
      python -m hybrid.train -m ablation=main_table_dense profile=${profile} seed=${seeds}
      hydra/launcher=joblib hydra.launcher.n_jobs=${jobs} num_threads=${threads}
      && python -m hybrid.report --metrics main_table_dense --metrics-out metrics/main_table_dense.json --profile ${profile}
    deps:
      - hybrid
      - conf/config.yaml
      - conf/data
      - conf/env
      - conf/eval
      - conf/hydra
      - conf/model
      - conf/policy
      - conf/predict
      - conf/profile
      - conf/reward
      - conf/rl
      - conf/stage
      - conf/tracker
      - conf/tracking
      - conf/trainer
      - conf/ablation/main_table_dense.yaml
      - conf/row/main.yaml
      - conf/row/hybrid_residual.yaml
    params:
      - profile
      - seeds
      - jobs
      - threads
    metrics:
      - metrics/main_table_dense.json:
          cache: false
  hybrid_goal_width:
    # the hybrid on the σ = 0.5 m policy under Table 1's protocol (ablation=hybrid_goal_width; not a table of the paper)
    cmd: >-
      python -m hybrid.train -m ablation=hybrid_goal_width profile=${profile} seed=${seeds}
      hydra/launcher=joblib hydra.launcher.n_jobs=${jobs} num_threads=${threads}
      && python -m hybrid.report --metrics hybrid_goal_width --metrics-out metrics/hybrid_goal_width.json --profile ${profile}
    deps:
      - metrics/data.json
      - hybrid
      - conf/config.yaml
      - conf/data
      - conf/env
      - conf/eval
      - conf/hydra
      - conf/model
      - conf/policy
      - conf/predict
      - conf/profile
      - conf/reward
      - conf/rl
      - conf/stage
      - conf/tracker
      - conf/tracking
      - conf/trainer
      - conf/ablation/hybrid_goal_width.yaml
      - conf/row/main_sigma05.yaml
    params:
      - profile
      - seeds
      - jobs
      - threads
    metrics:
      - metrics/hybrid_goal_width.json:
          cache: false
  dl_epochs:
    # the DL stage trained four epochs beside the reference rows (ablation=dl_epochs; not a table of the paper)
    cmd: >-
      python -m hybrid.train -m ablation=dl_epochs profile=${profile} seed=${seeds}
      hydra/launcher=joblib hydra.launcher.n_jobs=${jobs} num_threads=${threads}
      && python -m hybrid.report --metrics dl_epochs --metrics-out metrics/dl_epochs.json --profile ${profile}
    deps:
      - metrics/data.json
      - hybrid
      - conf/config.yaml
      - conf/data
      - conf/env
      - conf/eval
      - conf/hydra
      - conf/model
      - conf/policy
      - conf/predict
      - conf/profile
      - conf/reward
      - conf/rl
      - conf/stage
      - conf/tracker
      - conf/tracking
      - conf/trainer
      - conf/ablation/dl_epochs.yaml
      - conf/row/dl_epochs4.yaml
    params:
      - profile
      - seeds
      - jobs
      - threads
    metrics:
      - metrics/dl_epochs.json:
          cache: false
  dl_table_epochs3:
    # Table 2 with the DL stage trained three epochs (ablation=dl_table_epochs3; not a table of the paper)
    cmd: >-
      python -m hybrid.train -m ablation=dl_table_epochs3 profile=${profile} seed=${seeds}
      hydra/launcher=joblib hydra.launcher.n_jobs=${jobs} num_threads=${threads}
      && python -m hybrid.report --metrics dl_table_epochs3 --metrics-out metrics/dl_table_epochs3.json --profile ${profile}
    deps:
      - metrics/data.json
      - hybrid
      - conf/config.yaml
      - conf/data
      - conf/env
      - conf/eval
      - conf/hydra
      - conf/model
      - conf/policy
      - conf/predict
      - conf/profile
      - conf/reward
      - conf/rl
      - conf/stage
      - conf/tracker
      - conf/tracking
      - conf/trainer
      - conf/ablation/dl_table_epochs3.yaml
      - conf/row/none.yaml
      - conf/row/type_attr.yaml
      - conf/row/dir_attr_type_stack.yaml
      - conf/row/type_attr_dir_stack.yaml
    params:
      - profile
      - seeds
      - jobs
      - threads
    metrics:
      - metrics/dl_table_epochs3.json:
          cache: false
  hybrid_dl_epochs4:
    # the residual hybrid on the DL stage at four epochs (ablation=hybrid_dl_epochs4; not a table of the paper)
    cmd: >-
      python -m hybrid.train -m ablation=hybrid_dl_epochs4 profile=${profile} seed=${seeds}
      hydra/launcher=joblib hydra.launcher.n_jobs=${jobs} num_threads=${threads}
      && python -m hybrid.report --metrics hybrid_dl_epochs4 --metrics-out metrics/hybrid_dl_epochs4.json --profile ${profile}
    deps:
      - metrics/data.json
      - hybrid
      - conf/config.yaml
      - conf/data
      - conf/env
      - conf/eval
      - conf/hydra
      - conf/model
      - conf/policy
      - conf/predict
      - conf/profile
      - conf/reward
      - conf/rl
      - conf/stage
      - conf/tracker
      - conf/tracking
      - conf/trainer
      - conf/ablation/hybrid_dl_epochs4.yaml
      - conf/row/hybrid_residual_epochs4.yaml
      - conf/row/dl_ensemble_epochs4.yaml
    params:
      - profile
      - seeds
      - jobs
      - threads
    metrics:
      - metrics/hybrid_dl_epochs4.json:
          cache: false
  report:
    cmd: python -m hybrid.report --profile ${profile}
    params:
      - profile
    deps:
      - hybrid/report.py
      - ablations
      - metrics/dl_table.json
      - metrics/rl_table.json
      - metrics/reward_weights.json
      - metrics/goal_width.json
      - metrics/main_table.json
      - metrics/main_table_dense.json
      - metrics/hybrid_goal_width.json
      - metrics/dl_epochs.json
      - metrics/dl_table_epochs3.json
      - metrics/hybrid_dl_epochs4.json
    outs:
      - reports/table1_main.md:
          cache: false
      - reports/table1_main_dense.md:
          cache: false
      - reports/table2_dl_heterogeneity.md:
          cache: false
      - reports/table3_rl.md:
          cache: false
      - reports/reward_weights.md:
          cache: false
      - reports/goal_width.md:
          cache: false
      - reports/hybrid_goal_width.md:
          cache: false
      - reports/dl_epochs.md:
          cache: false
      - reports/table2_dl_heterogeneity_epochs3.md:
          cache: false
      - reports/hybrid_dl_epochs4.md:
          cache: false
      - reports/claims.md:
          cache: false
      - reports/claims.json:
          cache: false
      - results:  # read back as well: the tables whose runs the store lacks come from here, so dvc keeps it
          cache: false
          persist: true
      - reports/README.md:
          cache: false
    plots:
      - reports/figures:
          cache: false
