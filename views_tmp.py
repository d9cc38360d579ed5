import time
from pathlib import Path
from service.kit.migrations import upgrade
from service.main import create_app
from tests.conftest import settings_for
from fastapi.testclient import TestClient
from service.presets.catalog import PRESETS
url="sqlite:////tmp/views-db/t2.db"; upgrade(url)
D=Path("tests/data/nhtsa-10146")
if __name__ == "__main__":
  with TestClient(create_app(settings_for(url))) as c:
    a=c.post("/v1/simulations?wait=true", json={}).json()
    b=c.post("/v1/simulations?wait=true", json={"preset":"barrier-four-mass"}).json()
    files = [("header", ("v10146.EV5", (D / "v10146.EV5").read_bytes(), "text/plain"))]
    files += [("channels", (f"v10146.{ch}", (D / f"v10146.{ch}").read_bytes(), "text/plain")) for ch in ("093","094")]
    p=c.post("/v1/pulses", files=files).json()
    st=c.post("/v1/studies", json={"kind":"sensitivity","preset":"paper-2026","n":64,"parameters":[{"path":"impact.peak_force","lower":36000,"upper":108000},{"path":"vehicle.chassis.damping","lower":2500,"upper":7500}]}).json()
    cal=c.post("/v1/calibrations", json={"name":"cal","pulse_id":p["id"],"channels":["093","094"],"preset":"camry-2018-sdof","target":"crush","window":{"start":0,"end":0.1},"parameters":[{"path":"model.elements.front_structure.stiffness","lower":1e5,"upper":5e6,"initial":3e5}]}).json()
    time.sleep(4)
    for path in [f"/simulations/{a['id']}", f"/simulations/{b['id']}?units=engineering", f"/compare?simulations={a['id']},{b['id']}", f"/pulses/{p['id']}", f"/studies/{st['id']}", f"/calibrations/{cal['id']}", "/simulations"]:
        t0=time.perf_counter(); r=c.get(path); dt=time.perf_counter()-t0
        print(path, r.status_code, len(r.text), f"{dt*1e3:.0f}ms", r.text[:500] if r.status_code!=200 else "")
        open("/tmp/views-page-"+path.split("/")[1].split("?")[0]+".html","w").write(r.text)
