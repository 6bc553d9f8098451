import sys, warnings; warnings.filterwarnings("ignore")
import numpy as np
from vrs_symbolic.params import load_gains
from vrs_symbolic.sim import simulate
from vrs_symbolic.metrics import compute_metrics
from vrs_symbolic.param_blocks import RobustOptions
from vrs_symbolic.symbolic.layouts import asmc_state_layout
from vrs_symbolic.tune.evaluate import resolve_case

def variant(name):
    g = load_gains("paper-robust")
    o = dict(per_channel=True, estimate_resistance=False, disturbance_observer=False)
    if name == "pc": return g.with_robust(RobustOptions(**o))
    if name == "paper": return load_gains("paper")
    if name == "robust": return g
    if name == "cand": return load_gains("reports/evidence/robust-reference/paper-robust-reference.toml")
    if name == "obs": return g.with_robust(RobustOptions(per_channel=True, disturbance_observer=True))
    if name == "estref": return g.with_robust(RobustOptions(per_channel=True, estimate_resistance=True, reference_regressor=True))
    if name == "turnref": return g.with_robust(RobustOptions(per_channel=True, estimate_resistance=True, reference_regressor=True), rate_roll=1e-9)
    if name == "rollref": return g.with_robust(RobustOptions(per_channel=True, estimate_resistance=True, reference_regressor=True), rate_turn=1e-9)
    o["estimate_resistance"] = True
    if name == "est": return g.with_robust(RobustOptions(**o))
    if name == "turn": return g.with_robust(RobustOptions(**o), rate_roll=1e-9)
    if name == "roll": return g.with_robust(RobustOptions(**o), rate_turn=1e-9)
    raise ValueError(name)

def run(case, g, seed, **kw):
    sc, path, fm = resolve_case(case).load()
    if path is None and case.endswith(".toml"):
        from vrs_symbolic.paths import Path
        path = Path.from_spec({k: v for k, v in sc.path.items() if k != "_base_dir"})
    if sc.name == "fig10" and kw.get("nonoise"): sc = sc.replace(speed_noise_mps=0.0)
    return simulate(sc, gains=g, path=path, formation=fm, seed=seed)

if __name__ == "__main__":
    case, names, seed = sys.argv[1], sys.argv[2].split(","), int(sys.argv[3])
    for n in names:
        g = variant(n); r = run(case, g, seed, nonoise=len(sys.argv) > 4)
        m = compute_metrics(r)["mean_pos_err_after_5s_m"]
        M = r.modules; t = np.arange(M.X.shape[0]) * r.scenario.dt; k5 = t >= 5
        line = f"{n}: err {m:.4f}"
        if g.robust_options.estimate_resistance:
            lay = asmc_state_layout(g.robust_options); i0 = lay.entries.index("theta_roll") if "theta_roll" in lay.entries else None
            ents = lay.entries; th = M.C[:, :, len(ents)-2-(4 if g.robust_options.disturbance_observer else 0):][:, :, :2] if False else None
            idx = [ents.index(e) for e in ents if e.startswith("theta")]
            th = M.C[:, :, idx]
            line += f" theta_roll mean {th[k5,:,0].mean():.3f} sd {th[k5,:,0].std():.3f}  theta_turn mean {th[k5,:,1].mean():.3f} sd {th[k5,:,1].std():.3f} frac at bound {np.mean((th[k5,:,1]<=0.501)|(th[k5,:,1]>=1.999)):.2f}"
        s = M.logs["s"]; om = M.X[:, :, 4]; tau = M.logs["tau"]
        line += f" | rms s_v {np.sqrt((s[k5,:,0]**2).mean()):.3f} s_w {np.sqrt((s[k5,:,1]**2).mean()):.3f} | frac |omega|<0.05 {np.mean(np.abs(om[k5])<0.05):.2f} | rms dtau {np.sqrt((np.diff(tau[k5],axis=0)**2).mean()):.2f}"
        print(line, flush=True)
