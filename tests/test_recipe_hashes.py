"""Today's recipes as config.json records them, pinned: a run's ``recipe_hash`` (the task's
recipes as its flags resolve them, ``hashes.recipe_hash``), its ``args`` and its ``recipe``,
for every built-in task, recipe kind and algorithm, at both presets and under the flags that
override a recipe. A change to how the configuration resolves that changes none of them
leaves every committed run's hashes as they are; a change to a recipe changes them on
purpose, and this table with it."""

import pytest

from cgail_jax import provenance, recipes
from cgail_jax.host import records
from cgail_jax.host.config import RunConfig
from cgail_jax.host.settings import resolve

ADVERSARIAL = ("gail", "cgail", "airl")
# Flags that override single fields of a recipe, on Hopper's and on the warm Ant's.
OVERRIDES = dict(num_envs=64, policy_min_std=0.3, policy_init_std=0.8, learning_rate=1e-4,
                 entropy_cost=1e-2, disc_learning_rate=1e-4, disc_updates=3,
                 disc_batch_size=128, bc_batch_size=32, bc_learning_rate=2e-3,
                 bc_entropy_weight=0.0, bc_l2_weight=1e-4, dagger_rounds_steps=7,
                 staggered_starts=True, init_from_bc=11, policy_delay=2,
                 matmul_precision="high", eval_episodes=8, seeds=3, seed=4)


def _cases() -> dict[str, dict]:
  cases = {}
  for task in recipes.TASKS:
    for algo in (*ADVERSARIAL, "bc", "dagger"):
      for preset in ("default", "smoke"):
        kinds = ["scratch"] + (["warm"] if task in recipes.WARM_START and algo in ADVERSARIAL
                               else [])
        for kind in kinds:
          cases[f"{task}/{algo}/{kind}/{preset}"] = dict(env=task, algo=algo, recipe=kind,
                                                         preset=preset)
  for algo in ("cgail", "bc", "dagger"):
    cases[f"hopper/{algo}/overrides"] = dict(env="hopper", algo=algo, **OVERRIDES)
  cases["ant/cgail/warm/overrides"] = dict(env="ant", algo="cgail", recipe="warm", **OVERRIDES)
  for algo in ("gail", "airl"):
    cases[f"walker2d/{algo}/horizon"] = dict(env="walker2d", algo=algo, fixed_horizon=True,
                                             normalize_reward=True)
  cases["hopper/cgail/alpha"] = dict(env="hopper", algo="cgail", k="0,10", alpha="0,-0.1",
                                     density_steps=50)
  cases["user/cgail/recipe_from"] = dict(env="tests.user_env:make_staggered", algo="cgail",
                                         recipe_from="swimmer")
  return cases


CASES = _cases()


# The flags when the hashes were pinned: one added since (e.g. a machine setting) changes
# no recorded value of these, and is tested where it is added.
PINNED_FLAGS = """env algo k alpha density_steps seeds seed recipe_from recipe preset total_steps
num_envs chunks eval_episodes eval_points learning_rate entropy_cost policy_min_std
policy_init_std disc_learning_rate disc_updates disc_batch_size bc_batch_size
bc_learning_rate bc_entropy_weight bc_l2_weight dagger_rounds_steps staggered_starts
fixed_horizon normalize_reward init_from_bc policy_delay matmul_precision devices
distributed coordinator_address num_processes process_id demos out resume max_seconds
force""".split()


def hashes_of(flags: dict) -> tuple[str, str, str]:
  """(recipe_hash, the hash of config.json's ``args`` (``PINNED_FLAGS``), of its
  ``recipe``), 16 hex digits."""
  s = resolve(RunConfig(**flags))
  args = records.args_record(s)
  return (provenance.json_hash(records.conditions_record(s))[:16],  # run_hashes' recipe_hash
          provenance.json_hash({k: args[k] for k in PINNED_FLAGS})[:16],
          provenance.json_hash(records.recipe_record(s))[:16])


PINNED = {
    'ant/gail/scratch/default': ('306f852ecbbfe887', 'f39ff0bbd55a2d4b', '4b903b78c44297d9'),
    'ant/gail/warm/default': ('4754f231a19b8e8d', 'da419d55a91cdeb2', '66967ac6f386e07d'),
    'ant/gail/scratch/smoke': ('7e0c6e80123c1fc2', '08585c483cf07ffe', 'c0039b068eecaa77'),
    'ant/gail/warm/smoke': ('62a156d913c70361', '7e0fa9c40110ba0c', 'b16794ccb071e90c'),
    'ant/cgail/scratch/default': ('306f852ecbbfe887', 'ac02f556a7fde7d6', '4b903b78c44297d9'),
    'ant/cgail/warm/default': ('4754f231a19b8e8d', '97465491291558f8', '66967ac6f386e07d'),
    'ant/cgail/scratch/smoke': ('7e0c6e80123c1fc2', 'ca58e53f3257b5ff', 'c0039b068eecaa77'),
    'ant/cgail/warm/smoke': ('62a156d913c70361', 'f54c14978ef8568c', 'b16794ccb071e90c'),
    'ant/airl/scratch/default': ('306f852ecbbfe887', 'a1b14a8cd939cc10', '835ab3202651eb7c'),
    'ant/airl/warm/default': ('4754f231a19b8e8d', '8932bdb711a06596', 'caa29042269e46a0'),
    'ant/airl/scratch/smoke': ('7e0c6e80123c1fc2', '712545f00f4ad19a', '5509b545b6f63ae2'),
    'ant/airl/warm/smoke': ('62a156d913c70361', '2108f4cb8fa82101', '5384e128ef85a033'),
    'ant/bc/scratch/default': ('306f852ecbbfe887', '5398f424d5d06885', '4b903b78c44297d9'),
    'ant/bc/scratch/smoke': ('7e0c6e80123c1fc2', 'e5415d29fe5e6838', 'c0039b068eecaa77'),
    'ant/dagger/scratch/default': ('306f852ecbbfe887', 'fe70062ba097b5f1', '4b903b78c44297d9'),
    'ant/dagger/scratch/smoke': ('7e0c6e80123c1fc2', '37624b28d5fc85fe', 'c0039b068eecaa77'),
    'halfcheetah/gail/scratch/default':
        ('c4503ca09adbeb60', '156ef63f6d73ea7c', 'dc792ea4328c6e30'),
    'halfcheetah/gail/warm/default': ('f457d762eeea0fd0', '196043bed41b5589', 'b244702127f89349'),
    'halfcheetah/gail/scratch/smoke': ('60461f51c2721ceb', '3e729a19aa06536e', 'dd658b1bc15f4612'),
    'halfcheetah/gail/warm/smoke': ('f9b67aebdeb04ce6', 'ca7b8414d338bdb2', '2581a2edd61beb0b'),
    'halfcheetah/cgail/scratch/default':
        ('c4503ca09adbeb60', 'ce6a6dacff1253a2', 'dc792ea4328c6e30'),
    'halfcheetah/cgail/warm/default': ('f457d762eeea0fd0', '89641998e785ed09', 'b244702127f89349'),
    'halfcheetah/cgail/scratch/smoke': ('60461f51c2721ceb', '3bcd9d7e023bd56e', 'dd658b1bc15f4612'),
    'halfcheetah/cgail/warm/smoke': ('f9b67aebdeb04ce6', '4a1214a8560673c1', '2581a2edd61beb0b'),
    'halfcheetah/airl/scratch/default':
        ('c4503ca09adbeb60', 'c4e6a7b2b377a384', '8bbbda8a74e877f2'),
    'halfcheetah/airl/warm/default': ('f457d762eeea0fd0', '053c2086f4b923a9', '5235a9b579c1fae1'),
    'halfcheetah/airl/scratch/smoke': ('60461f51c2721ceb', 'a34f69821e2a8288', '1b63dc56f439fa9a'),
    'halfcheetah/airl/warm/smoke': ('f9b67aebdeb04ce6', '2182c7bd125add72', '045ee0a1d5a7453d'),
    'halfcheetah/bc/scratch/default': ('c4503ca09adbeb60', '7221e8b3039cf5e4', 'dc792ea4328c6e30'),
    'halfcheetah/bc/scratch/smoke': ('60461f51c2721ceb', '98f034892a2a9de8', 'dd658b1bc15f4612'),
    'halfcheetah/dagger/scratch/default':
        ('c4503ca09adbeb60', 'c3df431ebcc8ece0', 'dc792ea4328c6e30'),
    'halfcheetah/dagger/scratch/smoke':
        ('60461f51c2721ceb', 'aacb81b00d85e1a0', 'dd658b1bc15f4612'),
    'hopper/gail/scratch/default': ('692c0144c8984295', '0d9f6a56b1820594', '307dd16e58e065d3'),
    'hopper/gail/scratch/smoke': ('44a053b6b03056fd', '9db6f677a244bbba', '2c6adb4d1ad8c48f'),
    'hopper/cgail/scratch/default': ('692c0144c8984295', '3ac14fb3edafaca8', '307dd16e58e065d3'),
    'hopper/cgail/scratch/smoke': ('44a053b6b03056fd', '5fc525304e7ab399', '2c6adb4d1ad8c48f'),
    'hopper/airl/scratch/default': ('692c0144c8984295', '140def1768de9c19', 'aa644f5d2a1f11cd'),
    'hopper/airl/scratch/smoke': ('44a053b6b03056fd', '8d92a4923f13d42d', '0d79029baf240359'),
    'hopper/bc/scratch/default': ('692c0144c8984295', '4d9abbfe59c121c6', '307dd16e58e065d3'),
    'hopper/bc/scratch/smoke': ('44a053b6b03056fd', 'a5005a9e5df320b0', '2c6adb4d1ad8c48f'),
    'hopper/dagger/scratch/default': ('692c0144c8984295', '178e0c775b73fb20', '307dd16e58e065d3'),
    'hopper/dagger/scratch/smoke': ('44a053b6b03056fd', '0d366e7cb15c671b', '2c6adb4d1ad8c48f'),
    'swimmer/gail/scratch/default': ('e729c2835aae269d', 'b2b99fc9b3369c77', '8a99d6d85c0bbbf7'),
    'swimmer/gail/scratch/smoke': ('2e5b3d42045111db', '5f60ace1ccbdb1ac', '13466523427c9b0b'),
    'swimmer/cgail/scratch/default': ('e729c2835aae269d', '91d7bdbb018985b5', '8a99d6d85c0bbbf7'),
    'swimmer/cgail/scratch/smoke': ('2e5b3d42045111db', 'c266c1cb797ca704', '13466523427c9b0b'),
    'swimmer/airl/scratch/default': ('e729c2835aae269d', '37d62a1fd458a33c', '0f51f4312b4cc4f9'),
    'swimmer/airl/scratch/smoke': ('2e5b3d42045111db', 'a342efba985a3e59', '16b22f1c4d984b17'),
    'swimmer/bc/scratch/default': ('e729c2835aae269d', '28df08366971642a', '8a99d6d85c0bbbf7'),
    'swimmer/bc/scratch/smoke': ('2e5b3d42045111db', '6e2b709fae6c116e', '13466523427c9b0b'),
    'swimmer/dagger/scratch/default': ('e729c2835aae269d', '81b4d9bba54dc11c', '8a99d6d85c0bbbf7'),
    'swimmer/dagger/scratch/smoke': ('2e5b3d42045111db', '94b9411ce5ad4d49', '13466523427c9b0b'),
    'walker2d/gail/scratch/default': ('b12645ba7ef2e196', 'c25c924bf5eb32e3', '00589e0b423aa362'),
    'walker2d/gail/warm/default': ('df05d51430777aad', '6580586d831fdfa4', '225c92ee2bfd9bd4'),
    'walker2d/gail/scratch/smoke': ('096a2ed18e47ba5e', 'deddfdc5acf27fe9', 'fc046971cafaa400'),
    'walker2d/gail/warm/smoke': ('76949a4c11dbfb12', '0e382559402f7540', '1126800e00d16915'),
    'walker2d/cgail/scratch/default': ('b12645ba7ef2e196', '6af6c20d39cd5a52', '00589e0b423aa362'),
    'walker2d/cgail/warm/default': ('df05d51430777aad', '8eab373e2b0fd539', '225c92ee2bfd9bd4'),
    'walker2d/cgail/scratch/smoke': ('096a2ed18e47ba5e', '7b55e7c32f19f1be', 'fc046971cafaa400'),
    'walker2d/cgail/warm/smoke': ('76949a4c11dbfb12', 'f9bef56561d078b4', '1126800e00d16915'),
    'walker2d/airl/scratch/default': ('b12645ba7ef2e196', '47ddd990e656419c', '43d1e0a55b78812e'),
    'walker2d/airl/warm/default': ('df05d51430777aad', '388b081af76c7fbe', '6f620b9b0fe30194'),
    'walker2d/airl/scratch/smoke': ('096a2ed18e47ba5e', '6892ec5d3c286d65', '168a5040798e0a1b'),
    'walker2d/airl/warm/smoke': ('76949a4c11dbfb12', 'aec457ca08c1a785', 'b0e51ea0ad66612f'),
    'walker2d/bc/scratch/default': ('b12645ba7ef2e196', 'c7c96b62fe10d006', '00589e0b423aa362'),
    'walker2d/bc/scratch/smoke': ('096a2ed18e47ba5e', '4df9fe98e09cdcfe', 'fc046971cafaa400'),
    'walker2d/dagger/scratch/default': ('b12645ba7ef2e196', 'afd8a2b3fbc1eafb', '00589e0b423aa362'),
    'walker2d/dagger/scratch/smoke': ('096a2ed18e47ba5e', 'a4112f403000217d', 'fc046971cafaa400'),
    'pointmass/gail/scratch/default': ('cb5eece9ebbd0f15', '2578ca33328f2ebb', 'b0a137eca5a75e4a'),
    'pointmass/gail/scratch/smoke': ('012d596ae51f88e2', 'cf86345a7f941582', 'c2f7c890db7eb281'),
    'pointmass/cgail/scratch/default': ('cb5eece9ebbd0f15', '54b1dfab57c6d8fd', 'b0a137eca5a75e4a'),
    'pointmass/cgail/scratch/smoke': ('012d596ae51f88e2', '8312152be5d6fd18', 'c2f7c890db7eb281'),
    'pointmass/airl/scratch/default': ('cb5eece9ebbd0f15', 'aab32af091a2374a', '1b0c37464c5ea0e9'),
    'pointmass/airl/scratch/smoke': ('012d596ae51f88e2', '8aeb99c2c60d5419', '5404f335d4b8cff2'),
    'pointmass/bc/scratch/default': ('cb5eece9ebbd0f15', 'c78dc1df069176d0', 'b0a137eca5a75e4a'),
    'pointmass/bc/scratch/smoke': ('012d596ae51f88e2', 'b388d9e27c6d909e', 'c2f7c890db7eb281'),
    'pointmass/dagger/scratch/default':
        ('cb5eece9ebbd0f15', '5ddfde105edc392e', 'b0a137eca5a75e4a'),
    'pointmass/dagger/scratch/smoke': ('012d596ae51f88e2', '3d55e71534b673f4', 'c2f7c890db7eb281'),
    'hopper/cgail/overrides': ('98712832e7338dbf', '017abe8c2f22f0eb', 'd57d0b8bc4442eac'),
    'hopper/bc/overrides': ('98712832e7338dbf', 'a37bea8fdfe69dc4', 'd57d0b8bc4442eac'),
    'hopper/dagger/overrides': ('98712832e7338dbf', '1687c5d830785096', 'd57d0b8bc4442eac'),
    'ant/cgail/warm/overrides': ('76bfef5051a70e99', '651a57ad8fe28ed6', '936a8fdc57a772ae'),
    'walker2d/gail/horizon': ('b12645ba7ef2e196', '55dca643c06f75c8', '43d1e0a55b78812e'),
    'walker2d/airl/horizon': ('b12645ba7ef2e196', 'e56f6b649e035656', '43d1e0a55b78812e'),
    'hopper/cgail/alpha': ('692c0144c8984295', '4a1c3864fe911edf', '307dd16e58e065d3'),
    'user/cgail/recipe_from': ('389f39fff0e464fd', '5d8a1f05b5ca597d', 'e1a1493a5383f9e2'),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_a_configuration_resolves_to_the_records_it_did(name, monkeypatch):
  # the demos' path is part of the recipe hash: relative, as from the repository's root
  monkeypatch.setenv("CGAIL_DATA_DIR", "data")
  assert hashes_of(CASES[name]) == PINNED[name]
