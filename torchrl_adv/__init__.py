"""torchrl-adv: attack, evaluate, analyse and defend RL policies with adversarial policies."""

# tensordict 0.14 looks for pandas (importlib.util.find_spec) on every tensor a TensorDictModule
# writes; with pandas already imported that check is a dict look-up (50 us -> 2 us per tensor).
import pandas  # noqa: F401
