"""HumanCompatibleAI imitation's two trajectory formats in and out, bit for bit.

The datasets directories are built with the ``datasets`` library the way imitation 1.x's
``serialize.save`` builds them (``Dataset.from_dict`` of per-trajectory arrays, then
``save_to_disk``), and exports are read back the way its ``serialize.load`` reads them; the
``imitation`` package itself is not needed. CPU only, seconds.
"""

import os
import stat
import sys

import datasets  # in the test extra: CI runs these rather than skipping them
import numpy as np
import pyarrow as pa
import pytest

from cgail_jax.data import demos, imitation_io
from test_demos import LENGTHS, TASK, TERMINAL, make_meta, make_trajectories

ACCEPTED = r"accepted: a directory written by imitation's serialize\.save"


def imitation_columns(obs, acts, rews, dtype=np.float32):
  """The columns imitation's ``trajectories_to_dict`` makes: one row per trajectory, infos
  jsonpickle-encoded (gymnasium's TimeLimit marks the truncated last step)."""
  infos = [["{}"] * len(a) for a in acts]
  for i, term in enumerate(TERMINAL):
    if not term:
      infos[i][-1] = '{"TimeLimit.truncated": true}'
  out = {"obs": [o.astype(dtype) for o in obs], "acts": [a.astype(dtype) for a in acts],
         "infos": infos, "terminal": list(TERMINAL)}
  if rews is not None:
    out["rews"] = [r.astype(dtype) for r in rews]
  return out


def one_line(excinfo):
  assert "\n" not in str(excinfo.value)
  return str(excinfo.value)


@pytest.fixture
def umask_022():
  old = os.umask(0o022)
  yield
  os.umask(old)


@pytest.mark.parametrize("rewards", [True, False])
@pytest.mark.parametrize("dtype", [np.float32, np.float64])  # gymnasium MuJoCo obs: float64
def test_import_a_dataset_saved_like_imitation(tmp_path, rewards, dtype):
  _, obs, acts, rews = make_trajectories(rewards=rewards)
  # imitation's serialize.save writes a directory even when the name ends in .npz.
  path = tmp_path / "expert.npz"
  datasets.Dataset.from_dict(imitation_columns(obs, acts, rews, dtype)).save_to_disk(str(path))
  t = imitation_io.import_imitation(path, TASK)
  np.testing.assert_array_equal(t.lengths, LENGTHS)
  np.testing.assert_array_equal(t.terminal, TERMINAL)
  assert t.obs.dtype == t.acts.dtype == np.float32
  assert t.obs.tobytes() == np.concatenate(obs).tobytes()
  assert t.acts.tobytes() == np.concatenate(acts).tobytes()
  if rewards:
    assert t.rews.tobytes() == np.concatenate(rews).tobytes()
  else:
    assert t.rews is None
  # What it imports, demos.save accepts and demos.load reads back.
  extra = {} if rewards else {"expert_return_mean": 3000.0, "expert_return_std": 10.0}
  demos.save(tmp_path / "demos" / "hopper.npz", t, make_meta(**extra))
  assert demos.load(TASK, data_dir=tmp_path).num_transitions == sum(LENGTHS)


@pytest.mark.parametrize("rewards", [True, False])
def test_datasets_export_reads_back_exactly(tmp_path, rewards, umask_022):
  t, obs, acts, rews = make_trajectories(rewards=rewards)
  out = imitation_io.export_imitation(t, tmp_path / "out")
  assert sorted(os.listdir(out)) == ["data-00000-of-00001.arrow", "dataset_info.json",
                                     "state.json"]
  assert sorted(os.listdir(tmp_path)) == ["out"]  # no temporary left behind
  assert stat.S_IMODE(out.stat().st_mode) == 0o755
  assert all(stat.S_IMODE(p.stat().st_mode) == 0o644 for p in out.iterdir())
  # Read as imitation's TrajectoryDatasetSequence does: a row per trajectory.
  ds = datasets.load_from_disk(str(out))
  assert ds.column_names == ["obs", "acts", "infos", "terminal"] + ["rews"] * rewards
  assert str(ds.data.schema.field("obs").type) == "list<item: list<item: float>>"
  # Lists spelt as datasets < 4 spells them, so that imitation on datasets 2.x-3.x reads it.
  shard = (out / "data-00000-of-00001.arrow").read_bytes()
  hf_meta = pa.ipc.open_stream(shard).schema.metadata[b"huggingface"].decode()
  for text in ((out / "dataset_info.json").read_text(), hf_meta):
    assert '"Sequence"' in text and '"List"' not in text
  assert len(ds) == len(LENGTHS)
  for i, row in enumerate(ds):
    assert np.asarray(row["obs"], np.float32).tobytes() == obs[i].tobytes()
    assert np.asarray(row["acts"], np.float32).tobytes() == acts[i].tobytes()
    assert row["infos"] == ["{}"] * LENGTHS[i] and row["terminal"] is TERMINAL[i]
    if rewards:
      assert np.asarray(row["rews"], np.float32).tobytes() == rews[i].tobytes()
  back = imitation_io.import_imitation(out, TASK)
  for key, a in t.arrays().items():
    assert back.arrays()[key].dtype == a.dtype and back.arrays()[key].tobytes() == a.tobytes()
  assert (back.rews is None) == (not rewards)


def test_datasets_export_of_a_task_and_overwrite(saved_task, tmp_path):
  t, data = saved_task
  out = imitation_io.export_imitation(TASK, tmp_path / "x.npz", data_dir=data, fmt="datasets")
  assert out.is_dir()  # fmt wins over the suffix, as in imitation's own save
  assert imitation_io.import_imitation(out, TASK).obs.tobytes() == t.obs.tobytes()
  with pytest.raises(demos.DemoExistsError, match="already exists"):
    imitation_io.export_imitation(t, out)
  t2 = make_trajectories(seed=1)[0]
  imitation_io.export_imitation(t2, out, overwrite=True)  # an existing directory: datasets
  assert imitation_io.import_imitation(out, TASK).obs.tobytes() == t2.obs.tobytes()
  with pytest.raises(demos.DemoError, match="x.npz: a directory; the npz format is a file"):
    imitation_io.export_imitation(t2, out, fmt="npz", overwrite=True)
  assert sorted(p.name for p in tmp_path.iterdir()) == ["data", "x.npz"]
  keep = tmp_path / "notes"
  keep.mkdir()
  with pytest.raises(demos.DemoError, match="is not a datasets directory; not replacing it"):
    imitation_io.export_imitation(t, keep, overwrite=True)


@pytest.fixture
def saved_task(tmp_path):
  t = make_trajectories()[0]
  demos.save(demos.demo_path(TASK, data_dir=tmp_path / "data"), t, make_meta())
  return t, tmp_path / "data"


def test_npz_export_import_round_trip(saved_task, tmp_path, umask_022):
  t, data = saved_task
  out = imitation_io.export_imitation(TASK, tmp_path / "exported.npz", data_dir=data)
  assert stat.S_IMODE(out.stat().st_mode) == 0o644
  # Read it the way imitation's serialize.load reads an npz (an independent reference).
  with np.load(out, allow_pickle=True) as npz:
    n = len(npz["indices"]) + 1
    obs = np.split(npz["obs"], npz["indices"] + np.arange(n - 1) + 1)
    acts = np.split(npz["acts"], npz["indices"])
    infos = np.split(npz["infos"], npz["indices"])
    rews = np.split(npz["rews"], npz["indices"])
    terminal = npz["terminal"]
  assert [len(a) for a in acts] == list(LENGTHS) and terminal.tolist() == list(TERMINAL)
  assert all(len(o) == len(a) + 1 for o, a in zip(obs, acts))
  assert all(len(i) == len(a) and i[0] == {} for i, a in zip(infos, acts))
  _, obs0, acts0, rews0 = make_trajectories()
  for got, want in zip(obs + acts + rews, obs0 + acts0 + rews0):
    assert got.tobytes() == want.tobytes()
  back = imitation_io.import_imitation(out, TASK)
  for key, a in t.arrays().items():
    assert back.arrays()[key].tobytes() == a.tobytes() and back.arrays()[key].dtype == a.dtype
  with pytest.raises(demos.DemoExistsError):
    imitation_io.export_imitation(t, out)


def test_import_an_npz_written_like_imitation(tmp_path):
  """Mirrors imitation's old ``types.save``: infos an object array of empty dicts, terminal
  from a list of bools, indices from a cumsum, float64 values, np.savez_compressed."""
  _, obs, acts, rews = make_trajectories()
  condensed = {
      "obs": np.concatenate(obs).astype(np.float64),
      "acts": np.concatenate(acts).astype(np.float64),
      "infos": np.concatenate([np.full(len(a), {}) for a in acts]),
      "terminal": np.array(list(TERMINAL)),
      "indices": np.cumsum([len(a) for a in acts[:-1]]),
      "rews": np.concatenate(rews).astype(np.float64),
  }
  path = tmp_path / "imitation.npz"
  with open(path, "wb") as f:
    np.savez_compressed(f, **condensed)
  t = imitation_io.import_imitation(path, TASK)
  np.testing.assert_array_equal(t.lengths, LENGTHS)
  assert t.obs.dtype == np.float32 and t.obs.tobytes() == np.concatenate(obs).tobytes()
  np.testing.assert_array_equal(t.terminal, TERMINAL)
  demos.save(tmp_path / "demos" / "hopper.npz", t, make_meta())
  assert demos.load(TASK, data_dir=tmp_path).num_transitions == 15
  # A single trajectory: imitation's cumsum of an empty list is float64 [].
  single = {"obs": obs[0], "acts": acts[0], "infos": np.full(7, {}), "terminal":
            np.array([False]), "indices": np.cumsum([])}
  np.savez_compressed(tmp_path / "one.npz", **single)
  assert imitation_io.import_imitation(tmp_path / "one.npz", TASK).lengths.tolist() == [7]
  with pytest.raises(demos.DemoError, match=r"obs has shape \(18, 11\), expected \[rows, 17\]"):
    imitation_io.import_imitation(path, "walker2d")


def test_npz_import_without_rewards(tmp_path):
  t = make_trajectories(rewards=False)[0]
  path = imitation_io.export_imitation(t, tmp_path / "norews.npz", infos=False)
  back = imitation_io.import_imitation(path, TASK)
  assert back.rews is None and np.isnan(back.returns()).all()
  with pytest.raises(demos.DemoError, match="without rewards need expert_return_mean"):
    demos.save(tmp_path / "demos" / "hopper.npz", back, make_meta())
  with np.load(path, allow_pickle=False) as npz:
    assert sorted(npz.files) == ["acts", "indices", "obs", "terminal"]


def test_a_directory_that_is_not_a_demo_set(tmp_path):
  (tmp_path / "notes.txt").write_text("hi")
  (tmp_path / "runs").mkdir()
  with pytest.raises(demos.DemoError) as info:
    imitation_io.import_imitation(tmp_path, TASK)
  assert one_line(info).startswith(f"{tmp_path}: not a demo set, a directory holding "
                                   f"notes.txt, runs/; accepted: a directory written by")
  with pytest.raises(demos.DemoError, match=f"not a demo set, an empty directory; {ACCEPTED}"):
    imitation_io.import_imitation(tmp_path / "runs", TASK)
  dd = datasets.DatasetDict({"train": datasets.Dataset.from_dict({"obs": [[[0.0]]]})})
  dd.save_to_disk(str(tmp_path / "dict"))
  with pytest.raises(demos.DemoError, match=r"a datasets DatasetDict \(splits \['train'\]\)"):
    imitation_io.import_imitation(tmp_path / "dict", TASK)


def test_a_dataset_of_other_columns_or_lengths(tmp_path):
  _, obs, acts, rews = make_trajectories()
  cols = imitation_columns(obs, acts, rews)
  datasets.Dataset.from_dict({"observations": cols["obs"], "actions": cols["acts"]}
                             ).save_to_disk(str(tmp_path / "other"))
  with pytest.raises(demos.DemoError) as info:
    imitation_io.import_imitation(tmp_path / "other", TASK)
  assert "a dataset without columns ['obs', 'acts', 'terminal'] (has ['observations', " \
         "'actions'])" in one_line(info)
  wide = {**cols, "acts": [np.pad(cols["acts"][0], ((0, 0), (0, 1)))] + cols["acts"][1:]}
  datasets.Dataset.from_dict(wide).save_to_disk(str(tmp_path / "wide"))
  with pytest.raises(demos.DemoError, match=r"column acts has rows of widths \[3, 4\]"):
    imitation_io.import_imitation(tmp_path / "wide", TASK)
  cols["obs"][1] = cols["obs"][1][:-1]  # T obs for T actions
  datasets.Dataset.from_dict(cols).save_to_disk(str(tmp_path / "short"))
  with pytest.raises(demos.DemoError, match=r"trajectory 1 has 3 obs rows and 3 actions; "
                                            r"need T \+ 1 for T actions"):
    imitation_io.import_imitation(tmp_path / "short", TASK)


def test_a_file_of_another_format(tmp_path):
  datasets.Dataset.from_dict(imitation_columns(*make_trajectories()[1:])).save_to_disk(
      str(tmp_path / "set"))
  arrow = tmp_path / "set" / "data-00000-of-00001.arrow"
  cases = {
      arrow: "an Arrow file, one shard of a datasets directory: pass the directory "
             f"{tmp_path / 'set'}",
      tmp_path / "obs.npy": "a .npy array",
      tmp_path / "demos.pkl": "a pickle",
      tmp_path / "demos.txt": "a file of another format (suffix '.txt', starts b'obs acts')",
  }
  np.save(tmp_path / "obs.npy", np.zeros(3))
  (tmp_path / "demos.pkl").write_bytes(b"\x80\x04K\x01.")
  (tmp_path / "demos.txt").write_text("obs acts rews\n")
  for path, what in cases.items():
    with pytest.raises(demos.DemoError) as info:
      imitation_io.import_imitation(path, TASK)
    assert one_line(info) == f"{path}: {what}; {imitation_io._ACCEPTED}"
  with pytest.raises(demos.DemoError, match="no such demo file or directory"):
    imitation_io.import_imitation(tmp_path / "absent", TASK)
  with pytest.raises(demos.DemoError, match=f"a directory, not an npz file; {ACCEPTED}"):
    imitation_io.import_imitation(tmp_path / "set", TASK, fmt="npz")
  with pytest.raises(demos.DemoError, match="unknown format 'hf'; formats: datasets, npz"):
    imitation_io.import_imitation(tmp_path / "set", TASK, fmt="hf")
  (tmp_path / "bad.npz").write_bytes(b"PK\x03\x04 truncated")
  with pytest.raises(demos.DemoError, match="bad.npz: not a readable npz"):
    imitation_io.import_imitation(tmp_path / "bad.npz", TASK)


def test_without_datasets_the_error_names_the_extra(tmp_path, monkeypatch):
  t = make_trajectories()[0]
  imitation_io.export_imitation(t, tmp_path / "set")
  monkeypatch.setitem(sys.modules, "datasets", None)  # import datasets -> ImportError
  for call in (lambda: imitation_io.import_imitation(tmp_path / "set", TASK),
               lambda: imitation_io.export_imitation(t, tmp_path / "set2")):
    with pytest.raises(imitation_io.MissingExtraError) as info:
      call()
    assert one_line(info) == ("imitation's datasets format needs the 'datasets' package: "
                              'pip install -e ".[imitation]"')
  assert isinstance(info.value, ImportError) and isinstance(info.value, demos.DemoError)
  imitation_io.export_imitation(t, tmp_path / "legacy.npz")  # the npz needs no extra


def rollout_like_imitation(task, lengths, seed=0):
  """Trajectories as imitation 1.0.1's ``rollout.generate_trajectories`` leaves them: every
  done flagged ``terminal``, the time limit's too."""
  spec = demos.envs.TASKS[task]
  rng = np.random.default_rng(seed)
  obs = [rng.normal(size=(n + 1, spec.observation_size)) for n in lengths]
  acts = [rng.uniform(-1, 1, size=(n, spec.action_size)) for n in lengths]
  return demos.Trajectories.from_episodes(obs, acts, None, [True] * len(lengths))


@pytest.mark.parametrize("fmt", ["datasets", "npz"])
def test_time_limit_dones_of_imitation_rollouts_import_as_truncations(tmp_path, fmt):
  # Hopper terminates: the 400-step episode fell, the two of 1000 steps met the time limit.
  # Swimmer never terminates, so even its 600-step episode (a shorter limit) was truncated.
  cases = {"hopper": ((1000, 400, 1000), [False, True, False], "2 of 3", "at the time limit"),
           "swimmer": ((1000, 600), [False, False], "2 of 2", "swimmer never terminates")}
  for task, (lengths, want, count, why) in cases.items():
    t = rollout_like_imitation(task, lengths)
    path = imitation_io.export_imitation(t, tmp_path / f"{task}.{fmt}", fmt=fmt)
    with pytest.warns(UserWarning, match=f"{count} trajectories flagged terminal taken as "
                                         f"time-limit truncations \\(.*{why}"):
      back = imitation_io.import_imitation(path, task)
    assert back.terminal.tolist() == want
    assert imitation_io.import_imitation(path, task, time_limit=None).terminal.all()
    demos.save(tmp_path / "demos" / f"{task}.npz", back,
               make_meta(task, expert_return_mean=1.0, expert_return_std=0.0))
    done = np.asarray(demos.load(task, data_dir=tmp_path).done)
    assert done.sum() == sum(want)  # a done only on a real termination's last transition
  # a 500-step limit on Hopper: its 400-step fall stays a termination
  t = rollout_like_imitation("hopper", (500, 400))
  path = imitation_io.export_imitation(t, tmp_path / "h500", fmt="datasets")
  with pytest.warns(UserWarning, match="1 of 2 .* at the time limit, 500 steps"):
    assert imitation_io.import_imitation(path, "hopper", time_limit=500).terminal.tolist() == [
        False, True]


def test_flags_that_need_no_change_import_without_a_warning(tmp_path, recwarn):
  t = make_trajectories()[0]  # Hopper, 7, 3, 5 steps: only the 3-step one terminal
  path = imitation_io.export_imitation(t, tmp_path / "set")
  assert imitation_io.import_imitation(path, TASK).terminal.tolist() == list(TERMINAL)
  assert not [w for w in recwarn if issubclass(w.category, UserWarning)]


def test_a_torch_file_is_named_as_one(tmp_path):
  """torch.save's zip (``<name>/data.pkl``, ``<name>/version``, ``<name>/data/0``), whatever
  its suffix, and a .pt of torch's older bare pickle: one line that names PyTorch, before
  any pickle is opened."""
  import zipfile
  paths = [tmp_path / "policy.pt", tmp_path / "weights.npz", tmp_path / "old.pth"]
  for path in paths[:2]:
    with zipfile.ZipFile(path, "w") as z:
      for name, data in (("data.pkl", b"\x80\x02}q\x00."), ("version", b"3\n"),
                         ("data/0", b"\x00" * 8)):
        z.writestr(f"{path.stem}/{name}", data)
  paths[2].write_bytes(b"\x80\x02\x8a\nl\xfc\x9cF\xf9 j\xa8P\x19.")
  for path in paths:
    for fmt in (None, "npz"):
      with pytest.raises(demos.DemoError) as info:
        imitation_io.import_imitation(path, TASK, fmt=fmt)
      assert one_line(info) == (f"{path}: a PyTorch file (torch.save), not trajectories; "
                                f"{imitation_io._ACCEPTED}")
