"""Reference-data acquisition: manifest contract, checksum verification, atomic writes."""
from __future__ import annotations

import csv
import hashlib
import os
from pathlib import Path

import pytest

from preprocessing.acquisition import reference_data as rd
from preprocessing.core.errors import LSSInputError, ReferenceDataError


def _mini_manifest(tmp_path: Path, files: dict[str, bytes], corrupt: str | None = None) -> tuple[Path, Path]:
    mirror = tmp_path / "mirror"
    rows = []
    for rel, content in files.items():
        p = mirror / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(content)
        sha = hashlib.sha256(content).hexdigest()
        if rel == corrupt:
            sha = "0" * 64
        rows.append({"path": rel, "dataset": "vhp_lss", "upstream_repo": "o/r", "commit": "a" * 40,
                     "upstream_path": rel, "sha256": sha, "bytes": len(content), "licence": "MIT",
                     "licence_file": next(iter(files))})   # a file of the manifest (as the real ones)
    manifest = tmp_path / "manifest.csv"
    with manifest.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=rd.MANIFEST_COLUMNS)
        w.writeheader()
        w.writerows(rows)
    return manifest, mirror


def test_manifest_pins_both_upstream_revisions(data_dir):
    all_entries = rd.read_manifest(data_dir / "reference_manifest.csv")
    assert len({e.path for e in all_entries}) == len(all_entries), "one row per file"
    entries = [e for e in all_entries if e.dataset != "spinebench"]
    assert len(entries) == 338
    assert not any("Thorax.obj" in e.path for e in entries), "the pipeline must never depend on Thorax.obj"
    assert {e.commit for e in entries} == {"bb81cb1f75c2d756a0d1a853954837435d2ebc14",
                                            "be99072efb46cb0e3cbc19ef444efc699343a238"}
    licences = {e.licence_file for e in entries}
    assert licences <= {e.path for e in entries}, "licence files travel with the data"
    e = next(x for x in entries if x.path.endswith("ChristophyMuscle.txt"))
    assert e.url.startswith("https://raw.githubusercontent.com/amir-abdi/artisynth-rl/be99072")


def test_manifest_spinebench_rows_pin_each_file_and_carry_the_licence(data_dir):
    """SpineBench (farghea/SpineBench, CC BY-NC 4.0): the licence, README, format and the tests of the five
    in vitro categories, each pinned to the upstream commit of that file version."""
    entries = [e for e in rd.read_manifest(data_dir / "reference_manifest.csv") if e.dataset == "spinebench"]
    cats = {"fe_rom_lumbar_fsu": 36, "fe_rom_lumbar_multi": 27, "fe_idp_invitro": 32, "fe_facet": 35,
            "fe_compression_stiffness": 11}
    for c, n in cats.items():
        assert sum(e.path.startswith(f"spinebench/bench/tests/{c}/") for e in entries) == n, c
    assert {"spinebench/LICENSE", "spinebench/README.upstream.md", "spinebench/bench/SCHEMA.md"} <= {e.path for e in entries}
    assert len(entries) == sum(cats.values()) + 3
    assert {e.licence for e in entries} == {"CC-BY-NC-4.0"} and {e.licence_file for e in entries} == {"spinebench/LICENSE"}
    assert {e.upstream_repo for e in entries} == {"farghea/SpineBench"}
    assert len({e.commit for e in entries}) > 1, "per-file commits"
    readme = next(e for e in entries if e.path == "spinebench/README.upstream.md")
    assert readme.upstream_path == "README.md"
    assert readme.url == f"https://raw.githubusercontent.com/farghea/SpineBench/{readme.commit}/README.md"


def test_obtain_copies_and_verifies(tmp_path):
    manifest, mirror = _mini_manifest(tmp_path, {"vhp_lss/a.txt": b"alpha", "vhp_lss/sub/b.txt": b"beta\r\n"})
    dest = tmp_path / "res"
    rec = rd.obtain(dest=dest, mirror=mirror, manifest=manifest, progress=False)
    assert rec["copied"] == 2 and rec["files"] == 2
    assert (dest / "vhp_lss/sub/b.txt").read_bytes() == b"beta\r\n"  # byte for byte, CRLF kept
    rec2 = rd.obtain(dest=dest, mirror=mirror, manifest=manifest, progress=False)
    assert rec2["copied"] == 0 and rec2["already_present"] == 2


def test_checksum_mismatch_names_file_and_both_hashes_and_leaves_nothing(tmp_path):
    manifest, mirror = _mini_manifest(tmp_path, {"vhp_lss/a.txt": b"alpha"}, corrupt="vhp_lss/a.txt")
    dest = tmp_path / "res"
    with pytest.raises(ReferenceDataError) as exc:
        rd.obtain(dest=dest, mirror=mirror, manifest=manifest, progress=False)
    msg = str(exc.value)
    assert "vhp_lss/a.txt" in msg and "0" * 64 in msg and hashlib.sha256(b"alpha").hexdigest() in msg
    assert not (dest / "vhp_lss/a.txt").exists()
    assert list((dest / "vhp_lss").iterdir()) == []  # no half-written temporary file


def test_existing_good_file_is_not_overwritten_by_a_bad_copy(tmp_path):
    manifest, mirror = _mini_manifest(tmp_path, {"vhp_lss/a.txt": b"alpha"})
    dest = tmp_path / "res"
    rd.obtain(dest=dest, mirror=mirror, manifest=manifest, progress=False)
    (dest / "vhp_lss/a.txt").write_bytes(b"tampered")          # local corruption is repaired from the mirror
    rd.obtain(dest=dest, mirror=mirror, manifest=manifest, progress=False)
    assert (dest / "vhp_lss/a.txt").read_bytes() == b"alpha"
    (mirror / "vhp_lss/a.txt").write_bytes(b"mirror broken")   # a broken source never replaces a good file
    (dest / "vhp_lss/a.txt").write_bytes(b"stale")
    with pytest.raises(ReferenceDataError):
        rd.obtain(dest=dest, mirror=mirror, manifest=manifest, progress=False)
    assert (dest / "vhp_lss/a.txt").read_bytes() == b"stale"


def test_missing_mirror_file_and_missing_mirror_folder(tmp_path):
    manifest, mirror = _mini_manifest(tmp_path, {"vhp_lss/a.txt": b"alpha"})
    (mirror / "vhp_lss/a.txt").unlink()
    with pytest.raises(ReferenceDataError, match=r"a\.txt.*missing from the reference mirror"):
        rd.obtain(dest=tmp_path / "res", mirror=mirror, manifest=manifest, progress=False)
    with pytest.raises(ReferenceDataError, match="does not exist"):
        rd.obtain(dest=tmp_path / "res", mirror=tmp_path / "nowhere", manifest=manifest, progress=False)


def test_offline_mirror_holds_every_manifest_file_with_its_checksum(data_dir):
    """The mirror named by LSS_REFERENCE_MIRROR (the offline copy CI uses) matches the manifest file by file."""
    mirror = os.environ.get(rd.MIRROR_ENV)
    if not mirror:
        pytest.skip(f"{rd.MIRROR_ENV} not set: no offline mirror to check (the download path is checked by obtain)")
    for e in rd.read_manifest(data_dir / "reference_manifest.csv"):
        f = Path(mirror) / e.path
        assert f.is_file(), f"{e.path} missing from the mirror"
        assert f.stat().st_size == e.bytes and rd.sha256_of(f) == e.sha256, e.path


def test_mirror_taken_from_environment(tmp_path, monkeypatch):
    manifest, mirror = _mini_manifest(tmp_path, {"vhp_lss/a.txt": b"alpha"})
    monkeypatch.setenv(rd.MIRROR_ENV, str(mirror))
    rec = rd.obtain(dest=tmp_path / "res", manifest=manifest, progress=False)
    assert rec["source"] == str(mirror.resolve())


@pytest.mark.parametrize("field,value,expected", [
    ("sha256", "xyz", "64 hex digits"),
    ("bytes", "ten", "an integer"),
    ("path", "../escape.txt", "a relative path"),
])
def test_bad_manifest_line_is_named(tmp_path, field, value, expected):
    manifest, _ = _mini_manifest(tmp_path, {"vhp_lss/a.txt": b"alpha", "vhp_lss/b.txt": b"b"})
    rows = list(csv.DictReader(manifest.open()))
    rows[1][field] = value
    with manifest.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=rd.MANIFEST_COLUMNS)
        w.writeheader()
        w.writerows(rows)
    with pytest.raises(LSSInputError) as exc:
        rd.read_manifest(manifest)
    assert "line 3" in str(exc.value) and expected in str(exc.value) and str(manifest) in str(exc.value)


def test_resources_fixture_matches_manifest(resources, data_dir):
    for e in rd.read_manifest(data_dir / "reference_manifest.csv")[::25]:
        assert rd.sha256_of(resources / e.path) == e.sha256


def test_changed_resource_after_its_verified_copy_names_file_and_both_hashes(tmp_path):
    import json

    manifest, mirror = _mini_manifest(tmp_path, {"vhp_lss/a.txt": b"alpha", "vhp_lss/sub/b.txt": b"beta\n"})
    dest = tmp_path / "res"
    rec = rd.obtain(dest=dest, mirror=mirror, manifest=manifest, progress=False)
    record = dest / "reference_data.json"
    record.write_text(json.dumps(rec))
    assert rd.verify_record(record) == 2
    want = hashlib.sha256(b"beta\n").hexdigest()
    (dest / "vhp_lss/sub/b.txt").write_bytes(b"beta!\n")          # edited after the verified copy
    with pytest.raises(ReferenceDataError) as ei:
        rd.verify_record(record)
    msg = str(ei.value)
    assert ei.value.file == str(dest / "vhp_lss/sub/b.txt")
    assert want in msg and hashlib.sha256(b"beta!\n").hexdigest() in msg and "changed" in msg
    (dest / "vhp_lss/sub/b.txt").unlink()
    with pytest.raises(ReferenceDataError, match="missing"):
        rd.verify_record(record)
    # restoring the copy (what the reference_data rule does) makes the folder valid again
    rd.obtain(dest=dest, mirror=mirror, manifest=manifest, progress=False)
    assert rd.verify_record(record) == 2
    # a record without the file list (older layout) is not trusted
    record.write_text(json.dumps({k: v for k, v in rec.items() if k != rd.RECORD_FILES}))
    with pytest.raises(ReferenceDataError, match="verified_files"):
        rd.verify_record(record)
    record.write_text("{not json")
    with pytest.raises(LSSInputError, match="line 1"):
        rd.verify_record(record)
