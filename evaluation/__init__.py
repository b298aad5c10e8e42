"""The CPU evaluation suite: policies rolled out in C MuJoCo (the twin of envs/twin.py) over terrains, commands
and seeds. Every learning claim of the project is measured here.

    episodes      the suite's episodes, command classes, splits, and what each draws from its identity
    policy        the Policy protocol, picklable factories, the standing baseline
    runner        fixed-size lockstep groups of episodes in the twin, in this process or on worker processes
    tally         per-episode metrics and success (the whole command tracked)
    stats         Wilson and mean intervals, rows per policy x terrain x level
    report        suite.json / .csv / success.png and the console table and summary
    run           EvalRun (`train.py eval`) and evaluate()
    sim2sim       the same episodes in MJX (`--also-mjx`)
    terrain_file  a user's height map (.npy / .png)
    video         one episode to .mp4

Imports common and envs only: policies come in as factories, whatever trained them.
"""
