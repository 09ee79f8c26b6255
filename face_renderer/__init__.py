"""Action/environment layers: touch class -> emotion -> iCub LED face codes -> rendered face."""
