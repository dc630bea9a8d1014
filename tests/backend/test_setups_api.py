"""Setups: TOML and JSON bodies, validation errors with key and value, versions."""

from __future__ import annotations

import tomllib

from tests.backend.factories import pf24_texts, sine_dac_files, upload_event

TOML = {"Content-Type": "application/toml"}


def test_post_toml_and_json_forms(client):
    vt, pt = pf24_texts()
    r = client.post("/api/vehicles", content=vt, headers=TOML)
    assert r.status_code == 201, r.text
    v = r.json()
    assert v["name"] == "PF 2.4 FWD" and v["version"] == 1 and v["used"] is False
    assert v["toml"] == vt  # the text as given, comments included
    assert v["data"]["accelerometers"]["A"]["channels"] == ["1", "2", "3"]

    r = client.post("/api/powertrains", json=tomllib.loads(pt))
    assert r.status_code == 201, r.text
    p = r.json()
    assert p["data"]["mass_kg"] == 244.0
    assert tomllib.loads(p["toml"])["mass_kg"] == 244.0
    # same content in either form → same content hash
    p2 = client.post("/api/powertrains", content=pt, headers=TOML).json()
    assert p2["content_hash"] == p["content_hash"] and p2["id"] != p["id"]

    assert [x["id"] for x in client.get("/api/vehicles").json()] == [v["id"]]
    assert len(client.get("/api/powertrains").json()) == 2
    assert client.get(f"/api/powertrains/{p['id']}").json()["data"] == p["data"]
    # kinds are separate: a powertrain id is not a vehicle
    assert client.get(f"/api/vehicles/{p['id']}").status_code == 404

    r = client.post("/api/drivefile-params", content='preset = "thesis"\n', headers=TOML,
                    params={"name": "thesis recipe"})
    assert r.status_code == 201, r.text
    assert r.json()["name"] == "thesis recipe" and r.json()["data"]["preset"] == "thesis"


def test_validation_errors_name_key_and_value(client):
    vt, pt = pf24_texts()
    bad = pt.replace("mass_kg = 244.0", "mass_kg = -5.0")
    r = client.post("/api/powertrains", content=bad, headers=TOML)
    assert r.status_code == 422
    assert "mass_kg" in r.json()["detail"] and "-5.0" in r.json()["detail"]

    r = client.post("/api/powertrains", content=pt + "\nspring_color = 'red'\n", headers=TOML)
    assert r.status_code == 422
    assert "spring_color" in r.json()["detail"] and "unknown key" in r.json()["detail"]

    data = tomllib.loads(vt)
    data["accelerometers"]["A"]["wobble"] = 3
    r = client.post("/api/vehicles", json=data)
    assert r.status_code == 422 and "accelerometers.A.wobble" in r.json()["detail"]

    r = client.post("/api/vehicles", content="name = [unclosed", headers=TOML)
    assert r.status_code == 422 and "TOML" in r.json()["detail"]
    r = client.post("/api/vehicles", content="{not json", headers={"Content-Type":
                                                                      "application/json"})
    assert r.status_code == 422 and "JSON" in r.json()["detail"]
    r = client.post("/api/vehicles", content="x", headers={"Content-Type": "image/png"})
    assert r.status_code == 422 and "application/toml" in r.json()["detail"]
    r = client.post("/api/drivefile-params", content="lowpass_order = 99\n", headers=TOML)
    assert r.status_code == 422 and "lowpass_order" in r.json()["detail"]
    assert client.get("/api/vehicles").json() == []
    assert client.get("/api/powertrains").json() == []


def test_versions_and_immutability_once_used(client):
    vt, pt = pf24_texts()
    v = client.post("/api/vehicles", content=vt, headers=TOML).json()
    p = client.post("/api/powertrains", content=pt, headers=TOML).json()
    # unused: PUT edits in place
    softer = pt.replace("stiffness_n_per_mm = [2000.0, 2000.0, 2000.0]",
                        "stiffness_n_per_mm = [1500.0, 1500.0, 1500.0]", 1)
    r = client.put(f"/api/powertrains/{p['id']}", content=softer, headers=TOML)
    assert r.status_code == 200 and r.json()["id"] == p["id"]
    assert r.json()["data"]["mounts"]["A"]["stiffness_n_per_mm"] == [1500.0] * 3

    ev = upload_event(client, sine_dac_files(n=256)).json()
    r = client.post("/api/jobs", json={"kind": "full", "event_ids": [ev["id"]],
                                       "vehicle_id": v["id"], "powertrain_ids": [p["id"]]})
    assert r.status_code == 202, r.text
    assert client.get(f"/api/powertrains/{p['id']}").json()["used"] is True

    # used: PUT makes a new version and leaves the old one untouched
    stiffer = pt.replace("stiffness_n_per_mm = [2000.0, 2000.0, 2000.0]",
                         "stiffness_n_per_mm = [2400.0, 2400.0, 2400.0]", 1)
    r = client.put(f"/api/powertrains/{p['id']}", content=stiffer, headers=TOML)
    assert r.status_code == 201
    new = r.json()
    assert new["id"] != p["id"] and new["parent_id"] == p["id"] and new["version"] == 2
    assert new["root_id"] == p["id"] and new["used"] is False
    old = client.get(f"/api/powertrains/{p['id']}").json()
    assert old["data"]["mounts"]["A"]["stiffness_n_per_mm"] == [1500.0] * 3
    # POST with parent_id: "save as new version"
    r = client.post("/api/powertrains", content=stiffer, headers=TOML,
                    params={"parent_id": new["id"]})
    assert r.status_code == 201 and r.json()["version"] == 3
    assert r.json()["parent_id"] == new["id"] and r.json()["root_id"] == p["id"]
    # a parent of another kind, or missing
    r = client.post("/api/powertrains", content=stiffer, headers=TOML,
                    params={"parent_id": v["id"]})
    assert r.status_code == 404
    assert client.put("/api/vehicles/9999", content=vt, headers=TOML).status_code == 404
