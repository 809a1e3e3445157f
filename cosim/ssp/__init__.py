"""Reading system files: SSD/SSP/SSV/SSM, archives, safe XML, units."""
