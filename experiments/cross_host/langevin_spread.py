"""Spread of tests/test_ebm.py::test_langevin_concentrates_on_the_modes statistics over seeds (run under
ATEN_CPU_CAPABILITY=default etc. to see another CPU): python experiments/cross_host/langevin_spread.py 0 80"""
import sys, torch, numpy as np
sys.path.insert(0, str(__import__("pathlib").Path(__file__).resolve().parents[2]))
from tests.test_ebm import TwoModes, D
from policies.grasping.ebm import se3
from policies.grasping.ebm.sampler import SamplerConfig, langevin
torch.set_num_threads(1)
modes = [se3.exp(torch.tensor([0.5, 0.0, 0.05, 0.0, 2.0, 0.0], dtype=D)),
         se3.exp(torch.tensor([0.5, 0.08, 0.05, 1.5, 0.0, 0.0], dtype=D))]
fr, m0, m1 = [], [], []
for seed in range(int(sys.argv[1]), int(sys.argv[2])):
    gen = torch.Generator().manual_seed(seed)
    start = se3.exp(torch.tensor([0.5, 0.04, 0.05, 0.0, 0.0, 0.0], dtype=D)).expand(1, 256, 4, 4)
    start = start @ se3.exp(torch.randn(1, 256, 6, generator=gen, dtype=D) * torch.tensor([0.05] * 3 + [1.5] * 3, dtype=D))
    T = langevin(TwoModes(modes), {}, start.contiguous(), SamplerConfig(), gen)
    u = torch.stack([se3.log(torch.linalg.inv(m) @ T[0]) for m in modes], 0)
    near = (u[..., :3].norm(dim=-1) < 0.01) & (u[..., 3:].norm(dim=-1) < 0.1)
    fr.append(float(near.any(0).float().mean())); m0.append(int(near[0].sum())); m1.append(int(near[1].sum()))
    print(seed, fr[-1], m0[-1], m1[-1], flush=True)
fr = np.array(fr)
print("near-any: mean %.4f sd %.4f min %.4f max %.4f | mode0 min %d mode1 min %d" % (fr.mean(), fr.std(), fr.min(), fr.max(), min(m0), min(m1)))
