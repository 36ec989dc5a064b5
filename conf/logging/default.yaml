csv: true           # metrics.csv, one row per iteration
tensorboard: true   # tb/ event files (needs the `log` extra)
progress: true      # tqdm progress bar
