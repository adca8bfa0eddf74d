"""Issue 32, item 3: the 41k-parameter network (16 VN channels, hidden 64) trained to v2's full budget on v2's data,
side by side with v2 (``results.md``)."""
