"""Speed and reachability scripts: ``activegrasp bench world|env|map|views|sampler|rl|reach|energy``."""
