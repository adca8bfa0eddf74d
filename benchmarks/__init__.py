"""The benchmark: protocols, the runner, records, the report, and the speed scripts.

Every module here is part of the benchmark or one of its speed scripts (``tests/test_import_rules.py`` checks
that each is listed below). One-off studies live in the top-level ``experiments/`` folder, which is not
installed.

The benchmark (``activegrasp bench run`` / ``report``, ``activegrasp demo``, ``activegrasp scenes``):

========================  =======================================================================================
``cli``                   the ``activegrasp`` console script: subcommands -> modules
``protocol``              protocol TOML files -> validated :class:`~benchmarks.protocol.Protocol` and its trials
``methods``               ``"<selector>+<grasp policy>"`` method strings, parsed and built
``runner``                scheduling: which (method, trial) units still run, reuse, sittings; ``bench run``
``trial_worker``          one trial of one method -> its record (the shared episode loop inside)
``backends``              where trials run: this process, spawned processes, Ray actors
``records``               the results format: the record schema, reading (one rule for a torn line), appending
``host``                  the host facts a record carries and the key that says which hosts agree bit for bit
``stats``                 Wilson intervals, the exact McNemar test and its power, ECE
``summaries``             per-method summaries (SR, Wilson interval, ECE, times) and paired comparisons of records
``report``                tables, CSV and the leaderboard of results; ``bench report`` (``--html``: the website)
``plots``                 the report's PNG plots: SR with intervals, reliability diagrams, time per stage
``site/data``             the results website: records -> the page's data, grouped by protocol version
``site/thumbnails``       the website's thumbnails: recorded trials re-run (a kept-views run) and their drawings kept
``site/page``             the website's folder: ``index.html`` (style, script, data inline), plots, thumbnails
``kept_views``            ``bench run --keep-views``: each trial drawn by its worker, saved beside the results
``trial_drawing``         a trial drawn for the website: view thumbnails, the grasp sketch, the candidate cap
``replay``                ``activegrasp replay``: a video of one trial through its views and its grasp
``view_stats``            which views each method chose, from the records
``view_table``            the view-outcome table: K views x R grasp seeds per trial, from snapshots
``view_table_cli``        ``bench table``: build a table through the runner, print its figures and offline scores
``view_table_scores``     selectors scored offline on a table: their choices file, the figures, the docs block
``view_table_stats``      a view-outcome table's ceiling, floor, headroom and offline selector scores
``target_visibility``     how much of each scene object the first initial view sees (the ``least-visible`` target rule)
``protocol_pool``         a protocol's (scene, target) pairs as a scene pool index: training envs drawn like it
``table_bandit``          ``activegrasp train bandit``: an RL agent fitted to a view-outcome table (its samples)
``make_scenes``           regenerate the fixed benchmark scene files and scene pools
``mine_grasps``           ``data mine``: on-policy hard negatives, a grasp policy built by name for the data miner
``demo``                  ``make demo``: a few episodes and the view sheet
``view_sheet``            contact sheets of RGB-D views (the demo's picture)
========================  =======================================================================================

Speed scripts (``activegrasp bench world|env|map|views|sampler|rl|energy|reach``), in ``benchmarks/speed/``:

========================  =======================================================================================
``speed/world``           the simulated world: resets, renders, grasps, memory growth
``speed/env``             the Gymnasium env: reset, view step, grasp step, episode; vector envs
``speed/map``             the Gaussian map: compiled kernel vs the torch reference, ranking fidelity, updates
``speed/views``           decision time of every view selector, by phase
``speed/sampler``         Langevin sampler settings: decision time against sample quality
``speed/rl``              RL training steps per second with 1 and 2 env workers
``speed/energy_eval``     cost of one grasp-model evaluation by network size
``speed/reachability``    reachable candidate views, camera roll fixed vs free
========================  =======================================================================================
"""
